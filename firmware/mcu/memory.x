/* QEMU's mps2-an386 (Cortex-M4F): 4 MiB of ZBT SSRAM1 at 0x0 stands in for
   flash and 4 MiB of ZBT SSRAM2/3 at 0x20000000 for RAM. The image uses a
   small part of each, like a small MCU; the budgets (64 KiB of flash, 16 KiB
   of static RAM, 8 KiB of stack) are checked by check.sh, not by these sizes,
   so an image over budget still runs and its figures can be reported. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  /* Test data, not part of the product: the recorded tape (see README). */
  TAPE  : ORIGIN = 0x00100000, LENGTH = 1M
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}

SECTIONS
{
  .tape : ALIGN(4)
  {
    KEEP(*(.tape .tape.*));
  } > TAPE
} INSERT AFTER .rodata;

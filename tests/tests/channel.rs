//! paper-sim2 on the shared channel (swarm_sim::channel): the ideal radio
//! stays the default, the channel is deterministic per seed, and the
//! exchange's counters add up.

use swarm_sim::{RunResult, Scenario, World};
use swarm_tests::shipped;

fn run(s: &Scenario, duration_s: f64) -> RunResult {
    let mut s = s.clone();
    s.duration_s = duration_s;
    World::new(s).unwrap().run(None).unwrap()
}

#[test]
fn paper_sim2_channel_is_paper_sim2_on_a_busy_deterministic_medium() {
    let ideal = shipped("paper-sim2");
    let chan = shipped("paper-sim2-channel");
    assert_eq!(ideal.exchange.net.channel, None);
    assert_eq!(
        chan.exchange.net.channel,
        Some(swarm_sim::channel::ChannelConfig::IEEE_802_15_4)
    );
    let a = run(&chan, 3.0);
    let b = run(&chan, 3.0);
    let c = a.channel.expect("a channel report");
    assert_eq!(Some(c), b.channel);
    assert_eq!(a.exchange.attempts, b.exchange.attempts);
    // 48 robots proposing every 0.1 s fill 250 kbit/s.
    assert!(c.peak_utilisation > 0.5 && c.peak_utilisation <= 1.0, "{c:?}");
    assert!(c.frames_queued > 0, "{c:?}");
    // Round trips now take airtime; on the ideal radio they are 0.
    let rtt = a.exchange.attempts.rtt().unwrap();
    assert!(rtt.p50_s > 0.0, "{rtt:?}");
    let i = run(&ideal, 3.0);
    assert_eq!(i.channel, None);
    assert_eq!(i.exchange.attempts.rtt().unwrap().max_s, 0.0);
    for r in [&a, &i] {
        let x = &r.exchange;
        // Aborts by reason sum to the aborts; every attempt ended or is open.
        assert_eq!(x.attempts.aborts.total(), x.swap_aborts);
        let ended = x.goal_swaps + x.swap_aborts;
        assert!(
            x.attempts.started >= ended && x.attempts.started <= ended + 48,
            "{ended} of {}",
            x.attempts.started
        );
    }
}

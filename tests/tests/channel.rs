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
    assert!(c.frames_queued > 0, "{c:?}");
    // The ideal radio's schedule (48 robots proposing every 0.1 s, a beacon
    // a second) fills 250 kbit/s and loses frames to capacity.
    let mut unpaced = chan.clone();
    unpaced.exchange.period = ideal.exchange.period;
    unpaced.exchange.partners = ideal.exchange.partners;
    unpaced.exchange.swap = ideal.exchange.swap;
    let u = run(&unpaced, 3.0).channel.expect("a channel report");
    assert!(u.peak_utilisation > 0.9 && u.frames_lost_to_capacity > 0, "{u:?}");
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

#[test]
fn paper_sim2_channel_paces_the_exchange_within_a_quarter_of_the_medium() {
    // The start is the busy part: every robot beacons and wants to swap.
    let r = run(&shipped("paper-sim2-channel"), 12.0);
    let c = r.channel.expect("a channel report");
    assert!(c.peak_utilisation <= 0.25, "{c:?}");
    assert_eq!(c.frames_lost_to_capacity, 0, "{c:?}");
    assert!(r.exchange.goal_swaps > 0, "no swap in 12 s");
}

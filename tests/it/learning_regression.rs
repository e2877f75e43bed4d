//! Learning regression check (issue 9): a short run of the real learner (`LearnerCore`, the
//! onboard `ActorPolicy` acting) on a reduced task, the one-node check of
//! `examples/learn_one_node.rs`, which must beat the random policy by a wide, fixed margin.
//! Measured in release: random 13.5 %, trained 97 % after 10 000 steps; a margin of 50
//! points over both the random policy and the untrained actor cannot be passed by accident.

#[path = "../../server/examples/learn_one_node.rs"]
#[allow(dead_code)]
mod learn_one_node;

#[test]
fn the_learner_beats_the_random_policy_by_a_wide_margin_on_one_node() {
    let r = learn_one_node::run(10_000, false).unwrap();
    assert!(r.updates > 5_000, "{r:?}");
    let baseline = r.random.max(r.untrained);
    assert!(
        r.trained >= baseline + 0.5,
        "trained {:.1} % vs random {:.1} % and untrained {:.1} % ({} updates): the learner \
         no longer learns",
        100.0 * r.trained,
        100.0 * r.random,
        100.0 * r.untrained,
        r.updates
    );
}

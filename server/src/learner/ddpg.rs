//! DDPG — Lillicrap et al., "Continuous control with deep reinforcement learning", ICLR 2016
//! (arXiv:1509.02971) — the paper's DDPG baseline (§VI-A), in the form Fujimoto et al. run it
//! beside TD3 ("our DDPG", arXiv:1802.09477 §6.1) and CleanRL ships: one critic, the
//! deterministic policy gradient every update, soft targets for actor and critic, Gaussian
//! exploration noise added by the daemons. It is [`super::td3`] with TD3's three changes off
//! (no clipped double Q, no policy delay, no target smoothing), so the two baselines differ
//! in exactly what Fujimoto et al. changed and in nothing else.

use tch::Device;

use super::td3::{Td3, Td3Variant};
use crate::config::LearnerConfig;

/// The DDPG switches of the TD3 update.
pub fn variant() -> Td3Variant {
    Td3Variant {
        name: "ddpg",
        critics: 1,
        policy_delay: 1,
        target_noise: 0.0,
        target_noise_clip: 0.0,
    }
}

/// A DDPG learner from `cfg` (its `policy_delay` and target-noise fields are ignored).
pub fn new(cfg: &LearnerConfig, device: Device) -> Td3 {
    Td3::with_variant(cfg, device, variant())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::Learner;
    use crate::rng::Rng;

    #[test]
    fn one_critic_and_a_policy_step_every_update() {
        let cfg = crate::learner::td3::tests::small_cfg();
        let mut d = new(&cfg, Device::Cpu);
        assert_eq!((d.name(), d.variant().critics), ("ddpg", 1));
        let replay = crate::learner::td3::tests::filled_replay(256, 7);
        let mut rng = Rng::new(8);
        let mut buf = Vec::new();
        let a0 = d.actor().p.flat.copy();
        let s = d
            .update(&replay.sample(&mut rng, 64, Device::Cpu, &mut buf))
            .unwrap();
        // The actor moved on the first update (no delay); the one critic is reported twice.
        assert!(!d.actor().p.flat.equal(&a0));
        assert_eq!((s.qf1_loss, s.qf1_mean), (s.qf2_loss, s.qf2_mean));
        assert!(s.actor_loss != 0.0);
        assert_eq!(d.alpha(), None);
        // A TD3 learner of the same config has twice the critic parameters.
        let td3 = Td3::new(&cfg, Device::Cpu);
        let numel = |l: &Td3| l.state().unwrap().tensors["critic"].size()[0];
        assert!(numel(&td3) > numel(&d));
    }
}

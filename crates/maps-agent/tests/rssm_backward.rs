//! The RSSM's hand-written backward (`Rssm::observe_taped`, `Tape::backward`) against autograd
//! through `Rssm::observe`: the same weights, inputs, noise and loss of the states give the
//! same gradient in every RSSM weight and in the embedding, for both tapes: the fused Rust loop
//! that the CPU runs and the libtorch ops of other devices.

use maps_agent::nets::Compute;
use maps_agent::rssm::{Observed, Rssm, RssmSizes};
use tch::{nn::VarStore, Device, Kind, Tensor};

const T: i64 = 7;
const B: i64 = 3;

fn sizes() -> RssmSizes {
    RssmSizes {
        hidden: 12,
        deter: 10,
        stoch: 4,
        classes: 5,
        actions: 3,
        embed: 6,
    }
}

/// A loss that reads every output of the pass, weighted at random, with a KL term between the
/// posterior and the prior as the world model's.
fn loss_of(post: &Observed, w: &[Tensor; 4]) -> Tensor {
    let kl = maps_agent::dist::categorical_kl(&post.post_logits, &post.prior_logits);
    (&post.deter * &w[0]).sum(Kind::Float)
        + (&post.stoch * &w[1]).sum(Kind::Float)
        + (post.post_logits.tanh() * &w[2]).sum(Kind::Float)
        + (kl * &w[3]).sum(Kind::Float)
}

struct Grads {
    params: Vec<(String, Tensor)>,
    embed: Tensor,
    values: Tensor,
}

/// How the pass and its backward run.
#[derive(Clone, Copy, Debug)]
enum Pass {
    Autograd,
    /// `observe_taped`: on the CPU, the fused loop.
    Fused,
    /// `observe_taped_with_ops`: libtorch's ops step by step.
    Ops,
}

fn gradients(pass: Pass, is_first: &Tensor) -> Grads {
    tch::manual_seed(7);
    let s = sizes();
    let vs = VarStore::new(Device::Cpu);
    let rssm = Rssm::new(&(vs.root() / "rssm"), s, 1e-3, Compute::F32);
    // A linear "encoder" so that the embedding's gradient is a parameter's.
    let encoder = vs.root().var(
        "encoder",
        &[T, B, s.embed],
        tch::nn::Init::Randn {
            mean: 0.0,
            stdev: 1.0,
        },
    );
    let embed = &encoder * 1.5;
    // Time-major views of batch-major tensors, as the world model hands them.
    let action = Tensor::randint(s.actions, [B, T], (Kind::Int64, Device::Cpu))
        .one_hot(s.actions)
        .to_kind(Kind::Float)
        .transpose(0, 1);
    let uniform = Tensor::rand([B, T, s.stoch], (Kind::Float, Device::Cpu)).transpose(0, 1);
    let is_first = &is_first.transpose(0, 1).contiguous().transpose(0, 1);
    let w = [
        Tensor::randn([T, B, s.deter], (Kind::Float, Device::Cpu)),
        Tensor::randn([T, B, s.stoch_flat()], (Kind::Float, Device::Cpu)),
        Tensor::randn([T, B, s.stoch, s.classes], (Kind::Float, Device::Cpu)),
        Tensor::rand([T, B, s.stoch], (Kind::Float, Device::Cpu)),
    ];
    let taped = match pass {
        Pass::Autograd => None,
        Pass::Fused => Some(rssm.observe_taped(&embed, &action, is_first, &uniform)),
        Pass::Ops => Some(rssm.observe_taped_with_ops(&embed, &action, is_first, &uniform)),
    };
    let post = match taped {
        Some((post, tape)) => {
            assert_eq!(
                tape.fused(),
                matches!(pass, Pass::Fused),
                "{pass:?} ran the other tape"
            );
            loss_of(&post, &w).backward();
            tape.backward(&rssm);
            post
        }
        None => {
            let post = rssm.observe(&embed, &action, is_first, &uniform);
            loss_of(&post, &w).backward();
            post
        }
    };
    let mut params: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .filter(|(n, _)| n.starts_with("rssm."))
        .map(|(n, p)| (n, p.grad().copy()))
        .collect();
    params.sort_by(|a, b| a.0.cmp(&b.0));
    let values = Tensor::cat(&[post.deter.detach(), post.stoch.detach()], -1);
    Grads {
        params,
        embed: encoder.grad().copy(),
        values,
    }
}

fn max_rel_err(a: &Tensor, b: &Tensor) -> f64 {
    let scale = b.abs().max().double_value(&[]).max(1e-6);
    (a - b).abs().max().double_value(&[]) / scale
}

/// `tch::manual_seed` is global: the tests take turns.
static SEED: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn assert_same_gradients(is_first: &Tensor) {
    let _turn = SEED.lock().unwrap_or_else(|e| e.into_inner());
    let auto = gradients(Pass::Autograd, is_first);
    assert_eq!(
        auto.params.len(),
        14,
        "every RSSM weight: {:?}",
        auto.params.iter().map(|p| &p.0).collect::<Vec<_>>()
    );
    for pass in [Pass::Fused, Pass::Ops] {
        let taped = gradients(pass, is_first);
        // The forward values agree (autograd's straight-through sum may differ by a rounding,
        // the fused loop's sums by their order).
        let e = max_rel_err(&taped.values, &auto.values);
        assert!(e < 1e-5, "{pass:?}: forward values: relative error {e}");
        for ((name, a), (_, t)) in auto.params.iter().zip(&taped.params) {
            assert!(
                a.defined() && t.defined(),
                "{pass:?}: {name} has a gradient"
            );
            assert!(
                a.abs().max().double_value(&[]) > 0.0,
                "{name}'s gradient is not zero"
            );
            let e = max_rel_err(t, a);
            assert!(e < 1e-5, "{pass:?}: {name}: relative error {e}");
        }
        let e = max_rel_err(&taped.embed, &auto.embed);
        assert!(e < 1e-5, "{pass:?}: embedding: relative error {e}");
    }
}

#[test]
fn the_taped_backward_matches_autograd_within_one_episode() {
    let is_first = Tensor::zeros([T, B], (Kind::Float, Device::Cpu));
    let _ = is_first.get(0).fill_(1.0);
    assert_same_gradients(&is_first);
}

#[test]
fn the_taped_backward_matches_autograd_across_episode_resets() {
    // Sequences 0 and 2 start new episodes at steps 3 and 5: the state and the gradient
    // must stop there.
    let is_first = Tensor::zeros([T, B], (Kind::Float, Device::Cpu));
    let _ = is_first.get(0).fill_(1.0);
    let _ = is_first.get(3).get(0).fill_(1.0);
    let _ = is_first.get(5).get(2).fill_(1.0);
    assert_same_gradients(&is_first);
}

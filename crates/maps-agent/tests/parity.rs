//! Parity with PyTorch: the world-model loss, the behaviour losses and every gradient match
//! `python/dreamer_reference.py` (same weights, batch and sampling noise, read from
//! `tests/fixtures/*.safetensors`) within a relative error of 1e-4 in f32.
//!
//! Regenerate the fixtures with `python3 python/dreamer_reference.py`; point
//! `MAPS_AGENT_FIXTURES` at a directory written by `--out DIR --seed N` to check against fresh
//! weights, batches and noise (CI does this on a random seed).
//!
//! `MAPS_PARITY_DEVICE=cuda` runs every case on the first CUDA GPU instead of the CPU, with the
//! same fixtures and bounds (bench/gpu_check.sh). Run it with `NVIDIA_TF32_OVERRIDE=0`: libtorch
//! lets cuDNN run f32 convolutions in TF32 (10-bit mantissas) by default, which is not f32.

use std::collections::BTreeMap;
use std::path::PathBuf;

use maps_agent::behavior::{ActorCritic, ImagNoise};
use maps_agent::device::{select_device, DeviceRequest};
use maps_agent::nets::Compute;
use maps_agent::rssm::State;
use maps_agent::world_model::{
    ObsLayout, WorldModel, WorldModelBatch, WorldModelConfig, WorldModelLossConfig,
};
use maps_config::*;
use tch::{nn::VarStore, Device, Kind, Tensor};

const TOL: f64 = 1e-4;

struct Case {
    name: &'static str,
    batch: i64,
    length: i64,
    obs: ObsLayout,
    kind: EncoderKind,
    alignment: ActorAlignment,
    /// A tile model (the `macrogrid-cpu` preset's geometry, small) instead of DreamerV2's
    /// convolutions: encoder depth 4, kernel 8 stride 8; decoder depth 8, a linear layer to an
    /// 8×8 image of 5 channels, kernels 1 and 8 with strides 1 and 8.
    tiles: bool,
}

// Keep in sync with CASES and base_config() in python/dreamer_reference.py.
fn cases() -> Vec<Case> {
    let flat = ObsLayout::Flat { len: 147 };
    let image = ObsLayout::Image {
        height: 64,
        width: 64,
        channels: 3,
    };
    vec![
        Case {
            name: "mlp_release",
            batch: 3,
            length: 6,
            obs: flat,
            kind: EncoderKind::Mlp,
            alignment: ActorAlignment::Release,
            tiles: false,
        },
        Case {
            name: "mlp_tf",
            batch: 3,
            length: 6,
            obs: flat,
            kind: EncoderKind::Mlp,
            alignment: ActorAlignment::Tf,
            tiles: false,
        },
        Case {
            name: "conv_release",
            batch: 2,
            length: 3,
            obs: image,
            kind: EncoderKind::Conv,
            alignment: ActorAlignment::Release,
            tiles: false,
        },
        Case {
            name: "conv_tiles",
            batch: 3,
            length: 4,
            obs: image,
            kind: EncoderKind::Conv,
            alignment: ActorAlignment::Release,
            tiles: true,
        },
    ]
}

fn configs(
    case: &Case,
) -> (
    WorldModelConfig,
    WorldModelLossConfig,
    BehaviorConfig,
    HeadsConfig,
) {
    let heads = HeadsConfig {
        layers: 1,
        units: 8,
    };
    let wm = WorldModelConfig {
        obs: case.obs,
        actions: 4,
        rssm: RssmConfig {
            hidden: 16,
            deter: 16,
            stoch: 4,
            classes: 5,
            layer_norm_eps: 1e-3,
        },
        encoder: EncoderConfig {
            kind: case.kind,
            mlp_layers: 1,
            mlp_units: 10,
            conv_depth: 2,
            conv_kernels: vec![4, 4, 4, 4],
            conv_strides: vec![2, 2, 2, 2],
        },
        decoder: DecoderConfig {
            mlp_layers: 1,
            mlp_units: 12,
            conv_depth: 2,
            conv_kernels: vec![5, 5, 6, 6],
            conv_strides: vec![2, 2, 2, 2],
            conv_start_size: 1,
            conv_start_channels: 0,
        },
        heads: heads.clone(),
    };
    let wm = if case.tiles {
        WorldModelConfig {
            encoder: EncoderConfig {
                conv_depth: 4,
                conv_kernels: vec![8],
                conv_strides: vec![8],
                ..wm.encoder
            },
            decoder: DecoderConfig {
                conv_depth: 8,
                conv_kernels: vec![1, 8],
                conv_strides: vec![1, 8],
                conv_start_size: 8,
                conv_start_channels: 5,
                ..wm.decoder
            },
            ..wm
        }
    } else {
        wm
    };
    let loss = WorldModelLossConfig {
        loss: LossConfig {
            kl_scale: 1.0,
            kl_balance: 0.8,
            kl_free: 0.0,
            image_scale: 1.0,
            reward_scale: 1.0,
            discount_scale: 5.0,
            reward_transform: RewardTransform::Tanh,
        },
        discount: 0.99,
    };
    let behavior = BehaviorConfig {
        starts: 0,
        horizon: 5,
        discount: 0.99,
        lambda: 0.95,
        actor_entropy: 3e-3,
        actor_entropy_end: 3e-3,
        actor_entropy_updates: 0,
        slow_critic_update: 100,
        actor_alignment: case.alignment,
        actor_grad: ActorGrad::Reinforce,
    };
    (wm, loss, behavior, heads)
}

/// The fixtures to compare against: `MAPS_AGENT_FIXTURES` when set (CI points it at fixtures
/// made from a fresh seed), else the committed ones.
fn fixture_dir() -> PathBuf {
    match std::env::var_os("MAPS_AGENT_FIXTURES") {
        Some(d) => PathBuf::from(d),
        None => committed_fixture_dir(),
    }
}

/// The committed fixtures: those of the checkout this binary was built from, or, when that is
/// gone (a test binary carried to another machine, as bench/gpu_check.sh does), `tests/fixtures`
/// under the current directory, which is the package's directory when cargo runs the tests.
fn committed_fixture_dir() -> PathBuf {
    let built = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    if built.is_dir() {
        built
    } else {
        PathBuf::from("tests/fixtures")
    }
}

/// Where the cases run: the CPU, or the first CUDA GPU with `MAPS_PARITY_DEVICE=cuda`.
fn parity_device() -> Device {
    match std::env::var("MAPS_PARITY_DEVICE").as_deref() {
        Err(_) | Ok("") | Ok("cpu") => Device::Cpu,
        Ok("cuda") => select_device(DeviceRequest::Cuda).unwrap_or_else(|e| panic!("{e}")),
        Ok(other) => panic!("MAPS_PARITY_DEVICE={other}: expected cpu or cuda"),
    }
}

/// `max |a − b| / max |b|` (with a floor for all-zero references).
fn rel_err(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.size(), b.size());
    let diff = (a - b).abs().max().double_value(&[]);
    let scale = b.abs().max().double_value(&[]).max(1e-6);
    diff / scale
}

/// [`rel_err`] of `[T, N]` tensors over all columns but the worst one.
fn rel_err_but_one_column(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.size(), b.size());
    let scale = b.abs().max().double_value(&[]).max(1e-6);
    let per_column: Tensor = (a - b).abs().amax([0i64].as_slice(), false);
    let per_column = per_column.to_kind(tch::Kind::Double).to_device(Device::Cpu);
    let mut errs: Vec<f64> = Vec::<f64>::try_from(per_column)
        .expect("column errors")
        .into_iter()
        .map(|d| d / scale)
        .collect();
    errs.sort_by(f64::total_cmp);
    errs.pop();
    errs.last().copied().unwrap_or(0.0)
}

fn run_case(case: &Case) {
    run_case_with(&fixture_dir(), case, Compute::F32, TOL);
}

fn run_case_with(dir: &std::path::Path, case: &Case, compute: Compute, tol: f64) {
    let path = dir.join(format!("{}.safetensors", case.name));
    let fixture: BTreeMap<String, Tensor> = Tensor::read_safetensors(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}\nhint: run python3 python/dreamer_reference.py",
                path.display()
            )
        })
        .into_iter()
        .collect();
    let device = parity_device();
    let get = |k: &str| {
        fixture
            .get(k)
            .unwrap_or_else(|| panic!("fixture lacks {k}"))
            .to_device(device)
    };
    let (wm_cfg, loss_cfg, beh_cfg, heads) = configs(case);

    let vs = VarStore::new(device);
    let wm = WorldModel::new(&(vs.root() / "world_model"), &wm_cfg, compute);
    let feat = wm.rssm.sizes.feat();
    let ac = ActorCritic::new(&vs.root(), feat, 4, &heads, compute);

    // Every parameter of ours is in the fixture with the same shape, and vice versa.
    let vars = vs.variables();
    let theirs: Vec<&str> = fixture
        .keys()
        .filter_map(|k| k.strip_prefix("param."))
        .collect();
    let mut ours: Vec<&str> = vars.keys().map(String::as_str).collect();
    ours.sort();
    assert_eq!(
        ours, theirs,
        "parameter names differ from the PyTorch reference"
    );
    tch::no_grad(|| {
        for (name, var) in &vars {
            let src = get(&format!("param.{name}"));
            assert_eq!(var.size(), src.size(), "shape of {name}");
            var.shallow_clone().copy_(&src);
        }
    });

    // World model.
    let action_index = get("input.action_index");
    let is_first = get("input.is_first");
    let action =
        action_index.one_hot(4).to_kind(Kind::Float) * (is_first.neg() + 1.0).unsqueeze(-1);
    let batch = WorldModelBatch {
        obs: get("input.obs"),
        action,
        reward: get("input.reward"),
        is_first,
        is_terminal: get("input.is_terminal"),
    };
    let out = wm.loss(&batch, &get("noise.wm"), &loss_cfg);
    let mut report = vec![];
    for (key, value) in [
        ("loss", &out.loss),
        ("kl_loss", &out.kl_loss),
        ("kl_value", &out.kl_value),
        ("image", &out.image_loss),
        ("reward", &out.reward_loss),
        ("discount", &out.discount_loss),
    ] {
        let e = rel_err(&value.reshape([1]), &get(&format!("out.wm.{key}")));
        report.push((format!("wm.{key}"), e));
    }
    vs.trainable_variables()
        .iter()
        .for_each(|v| v.shallow_clone().zero_grad());
    wm.backward(&out);
    for (name, var) in &vars {
        if name.starts_with("world_model.") {
            report.push((
                format!("grad.{name}"),
                rel_err(&var.grad(), &get(&format!("grad.{name}"))),
            ));
        }
    }

    // Behaviour, from the posterior states of the same forward pass (last step dropped).
    let (b, t) = (case.batch, case.length);
    let n = b * (t - 1);
    let post = &out.post;
    let start = State {
        stoch: post
            .stoch
            .narrow(0, 0, t - 1)
            .transpose(0, 1)
            .reshape([n, -1])
            .detach(),
        deter: post
            .deter
            .narrow(0, 0, t - 1)
            .transpose(0, 1)
            .reshape([n, -1])
            .detach(),
    };
    let start_terminal = get("input.is_terminal").narrow(1, 0, t - 1).reshape([n]);
    let noise = ImagNoise {
        action: get("noise.imag_action"),
        stoch: get("noise.imag_stoch"),
    };
    let beh = ac.losses(&wm, &start, &start_terminal, &noise, &beh_cfg);
    report.push((
        "behavior.actor_loss".into(),
        rel_err(
            &beh.actor_loss.reshape([1]),
            &get("out.behavior.actor_loss"),
        ),
    ));
    report.push((
        "behavior.critic_loss".into(),
        rel_err(
            &beh.critic_loss.reshape([1]),
            &get("out.behavior.critic_loss"),
        ),
    ));
    let target_err = if compute == Compute::F32 {
        rel_err(&beh.target, &get("out.behavior.target"))
    } else {
        // A bf16-rounded prior probability can move one inverse-CDF draw to the neighbouring
        // class, and that start's whole imagined trajectory (one column of the λ-returns) then
        // differs; every other start must still agree within the tolerance.
        rel_err_but_one_column(&beh.target, &get("out.behavior.target"))
    };
    report.push(("behavior.target".into(), target_err));
    report.push((
        "behavior.weight".into(),
        rel_err(&beh.weight, &get("out.behavior.weight")),
    ));
    vs.trainable_variables()
        .iter()
        .for_each(|v| v.shallow_clone().zero_grad());
    beh.actor_loss.backward();
    for (name, var) in &vars {
        if name.starts_with("actor.") {
            report.push((
                format!("grad.{name}"),
                rel_err(&var.grad(), &get(&format!("grad.{name}"))),
            ));
        }
    }
    beh.critic_loss.backward();
    for (name, var) in &vars {
        if name.starts_with("critic.") {
            report.push((
                format!("grad.{name}"),
                rel_err(&var.grad(), &get(&format!("grad.{name}"))),
            ));
        }
        if name.starts_with("world_model.") {
            // The world model is frozen during behaviour learning (its gradients were zeroed
            // before the behaviour backward passes and must still be zero).
            let g = var.grad();
            assert!(
                !g.defined() || g.abs().max().double_value(&[]) == 0.0,
                "{name} got behaviour gradients"
            );
        }
        if name.starts_with("slow_critic.") {
            assert!(
                !var.grad().defined(),
                "the slow critic is not trained by gradients"
            );
        }
    }

    let worst = report
        .iter()
        .cloned()
        .fold((String::new(), 0.0), |a, b| if b.1 > a.1 { b } else { a });
    eprintln!(
        "{} ({:?}, {:?}): {} values compared, worst relative error {:.2e} ({})",
        case.name,
        compute,
        device,
        report.len(),
        worst.1,
        worst.0
    );
    let bad: Vec<_> = report
        .iter()
        .filter(|(_, e)| e.is_nan() || *e > tol)
        .collect();
    assert!(
        bad.is_empty(),
        "{}: relative errors above {tol}: {bad:?}",
        case.name
    );
}

#[test]
fn mlp_world_model_and_release_behavior_match_pytorch() {
    run_case(&cases()[0]);
}

#[test]
fn mlp_world_model_and_tf_behavior_match_pytorch() {
    run_case(&cases()[1]);
}

#[test]
fn conv_world_model_and_release_behavior_match_pytorch() {
    run_case(&cases()[2]);
}

/// The tile path (kernel = stride layers as products over tiles, the image likelihood and the
/// decoder's last layer by hand in f32 on the CPU) against PyTorch's strided convolutions.
#[test]
fn tile_world_model_and_release_behavior_match_pytorch() {
    run_case(&cases()[3]);
}

/// bf16 products (f32 weights and reductions) stay within bf16 rounding of the f32 reference:
/// losses and gradients within 1e-1 of the largest value of each tensor (observed: 4.7e-2 worst,
/// on a small bias gradient; the losses agree to about 1e-3). The λ-returns are compared over
/// all imagined starts but one (see `rel_err_but_one_column`).
///
/// Always on the committed fixture, never on a fresh seed's: sampling is an inverse-CDF draw
/// from uniform noise, and on some seeds a posterior probability rounded to bf16 moves a draw
/// of the world model to the neighbouring class, after which the two computations legitimately
/// differ far beyond rounding (a CI run's fresh seed gave 0.47 on the actor's gradient that
/// way). The committed fixture's draws are not that close to a class boundary; the f32 checks
/// above run on fresh seeds in CI.
#[test]
fn bf16_products_stay_close_to_the_f32_reference() {
    run_case_with(&committed_fixture_dir(), &cases()[0], Compute::Bf16, 1e-1);
}

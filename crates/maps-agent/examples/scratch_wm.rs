use std::time::Instant;
use maps_agent::agent::Dreamer;
use maps_agent::world_model::WorldModelLossConfig;
use maps_env::{ActionSpace, ObsKind, ObservationSpace};
use tch::{Kind, Tensor};
fn main() {
    let prec = std::env::args().nth(1).unwrap_or("f32".into());
    let sets = vec!["agent.device=\"cpu\"".to_string(), format!("agent.precision=\"{prec}\""), format!("agent.threads={}", std::env::var("TH").unwrap_or("2".into()))];
    let cfg = maps_config::resolve(&["microgrid-release"], &sets).unwrap().0.agent;
    let space = ObservationSpace { kind: ObsKind::Symbolic, shape: [7, 7, 3], high: 255 };
    let a = Dreamer::new(&cfg, &space, &ActionSpace { n: 7 }, 0).unwrap();
    let (b, t) = (25i64, 50i64);
    let batch = maps_agent::world_model::WorldModelBatch {
        obs: Tensor::randint(255, [b, t, 7, 7, 3], (Kind::Uint8, tch::Device::Cpu)),
        action: Tensor::zeros([b, t, 7], (Kind::Float, tch::Device::Cpu)),
        reward: Tensor::zeros([b, t], (Kind::Float, tch::Device::Cpu)),
        is_first: Tensor::zeros([b, t], (Kind::Float, tch::Device::Cpu)),
        is_terminal: Tensor::zeros([b, t], (Kind::Float, tch::Device::Cpu)),
    };
    let lc = WorldModelLossConfig { loss: cfg.loss.clone(), discount: 0.99 };
    let u = Tensor::rand([t, b, 8], (Kind::Float, tch::Device::Cpu));
    let emb = Tensor::randn([t, b, 50], (Kind::Float, tch::Device::Cpu));
    let act = Tensor::zeros([t, b, 7], (Kind::Float, tch::Device::Cpu));
    let isf = Tensor::zeros([t, b], (Kind::Float, tch::Device::Cpu));
    for _ in 0..2 { let o = a.world_model.loss(&batch, &u, &lc); o.loss.backward(); }
    let t0 = Instant::now(); for _ in 0..5 { let _o = tch::no_grad(|| a.world_model.loss(&batch, &u, &lc)); } println!("{prec} wm fwd nograd {:.1} ms", t0.elapsed().as_secs_f64()*200.0);
    let t0 = Instant::now(); for _ in 0..5 { let o = a.world_model.loss(&batch, &u, &lc); let _ = o.loss.double_value(&[]); } println!("{prec} wm fwd {:.1} ms", t0.elapsed().as_secs_f64()*200.0);
    let t0 = Instant::now(); for _ in 0..5 { let o = a.world_model.loss(&batch, &u, &lc); o.loss.backward(); } println!("{prec} wm fwd+bwd {:.1} ms", t0.elapsed().as_secs_f64()*200.0);
    let t0 = Instant::now(); for _ in 0..5 { let o = a.world_model.rssm.observe(&emb, &act, &isf, &u); o.stoch.sum(Kind::Float).backward(); } println!("{prec} observe fwd+bwd {:.1} ms", t0.elapsed().as_secs_f64()*200.0);
}

//! One Gymnasium environment in its own Python worker process.

use maps_env::{Action, ActionSpace, Env, EnvError, ObsKind, Observation, ObservationSpace, Step};

use crate::config::AtariConfig;
use crate::error::GymError;
use crate::id::{task_id_of, TASK_PREFIX};
use crate::protocol::{
    self, Handshake, StepHeader, FLAG_RESET, FLAG_TERMINATED, FLAG_TRUNCATED, OP_MAKE,
    PROTOCOL_VERSION, RESET_HEADER_LEN, STEP_HEADER_LEN,
};
use crate::resize::{rgb_to_gray, AreaResize};
use crate::shm::{frame_file_path, SharedFrames};
use crate::worker::Worker;

/// Where the episode stands, so that misuse is an error instead of a Python exception.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    NotReset,
    Running,
    Done,
}

/// How frames travel from a worker (docs/gym-bridge.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Transport {
    /// A two-slot file in `/dev/shm` that both processes map: no frame crosses the pipe.
    /// Falls back to [`Transport::Pipe`] where the worker cannot create it.
    #[default]
    SharedMemory,
    /// Frames follow each reply header on the worker's stdout.
    Pipe,
}

/// A Gymnasium environment stepped through a worker process (docs/gym-bridge.md).
///
/// For ALE ids the worker applies DreamerV2's preprocessing ([`AtariConfig`]) and sends the
/// max-pooled full screen; this side resizes it. Observations are `Rgb` `[h, w, 3]` or `Gray`
/// `[h, w, 1]` u8 frames of `config.size`.
///
/// A worker that fails (dies, raises an exception inside the environment) is an error of every
/// later call, never a panic: [`GymEnv::try_reset`] and [`GymEnv::try_step`] give the
/// [`GymError`], the [`Env`] implementation the same as [`EnvError::Failed`] (with the
/// worker's exit status and stderr tail), and out-of-range actions and steps after an
/// episode's end as [`EnvError::InvalidAction`] and [`EnvError::NotReset`].
pub struct GymEnv {
    /// `gym:` followed by the Gymnasium id.
    task: String,
    worker: Worker,
    handshake: Handshake,
    space: ObservationSpace,
    resize: AreaResize,
    /// Convert RGB frames of a generic env to gray before resizing.
    to_gray: bool,
    /// The wire frame, reused between steps (pipe transport).
    frame: Vec<u8>,
    /// The worker's frame slots (shared-memory transport).
    shared: Option<SharedFrames>,
    /// Used by the first `reset(None)`: an environment is seeded when it is built.
    build_seed: Option<u64>,
    phase: Phase,
    lives: i32,
}

/// A worker that was sent its make request and has not answered yet; lets a vector of
/// environments start all its workers before waiting for any.
pub(crate) struct Starting {
    task: String,
    worker: Worker,
    config: AtariConfig,
    seed: u64,
    /// The frame file the worker was asked to create.
    shm: Option<std::path::PathBuf>,
}

impl Starting {
    pub fn new(
        task_or_id: &str,
        config: &AtariConfig,
        seed: u64,
        transport: Transport,
    ) -> Result<Starting, GymError> {
        crate::config::validate(config)?;
        let id = task_or_id.strip_prefix(TASK_PREFIX).unwrap_or(task_or_id);
        if id.is_empty() {
            return Err(GymError::InvalidTask {
                task: task_or_id.into(),
            });
        }
        let mut worker = Worker::spawn(id)?;
        let shm = (transport == Transport::SharedMemory && cfg!(unix)).then(frame_file_path);
        let request = serde_json::json!({
            "protocol": PROTOCOL_VERSION,
            "id": id,
            "atari": crate::config::to_json(config),
            "shm": shm,
        });
        worker.send(&protocol::json_request(OP_MAKE, &request))?;
        Ok(Starting {
            task: task_id_of(id),
            worker,
            config: config.clone(),
            seed,
            shm,
        })
    }

    pub fn finish(mut self) -> Result<GymEnv, GymError> {
        let handshake = self.worker.read_json::<Handshake>();
        let handshake = match handshake {
            Ok(h) => h,
            Err(e) => {
                // The worker may have created the file before failing.
                if let Some(path) = &self.shm {
                    let _ = std::fs::remove_file(path);
                }
                return Err(e);
            }
        };
        let [fh, fw, fc] = handshake.frame_shape;
        let problem = if handshake.protocol != PROTOCOL_VERSION {
            Some(format!(
                "worker speaks protocol {}, expected {PROTOCOL_VERSION}",
                handshake.protocol
            ))
        } else if handshake.dtype != "uint8" {
            Some(format!(
                "frames of dtype {}, expected uint8",
                handshake.dtype
            ))
        } else if !(fc == 1 || fc == 3) || fh == 0 || fw == 0 {
            Some(format!(
                "frame shape {:?} is not [H, W, 1 or 3]",
                handshake.frame_shape
            ))
        } else if handshake.n_actions == 0 {
            Some("no actions".into())
        } else if handshake.pipeline == "ale" && (fc == 1) != self.config.grayscale {
            Some(format!(
                "ALE frames have {fc} channels but grayscale = {}",
                self.config.grayscale
            ))
        } else {
            None
        };
        if let Some(detail) = problem {
            return Err(self.worker.protocol(detail));
        }
        let shared = match (handshake.transport.as_str(), &self.shm) {
            ("pipe", _) => None,
            ("shm", Some(path)) => match SharedFrames::open(path, fh * fw * fc) {
                Ok(s) => Some(s),
                Err(e) => {
                    return Err(self
                        .worker
                        .protocol(format!("cannot map {}: {e}", path.display())))
                }
            },
            (other, _) => {
                return Err(self
                    .worker
                    .protocol(format!("unexpected transport {other:?}")))
            }
        };
        let to_gray = fc == 3 && self.config.grayscale;
        let channels = if to_gray { 1 } else { fc };
        let [h, w] = self.config.size;
        let space = ObservationSpace {
            kind: if channels == 1 {
                ObsKind::Gray
            } else {
                ObsKind::Rgb
            },
            shape: [h, w, channels],
            high: 255,
        };
        Ok(GymEnv {
            task: self.task,
            worker: self.worker,
            resize: AreaResize::new([fh, fw], [h, w], channels),
            space,
            to_gray,
            frame: if shared.is_some() {
                Vec::new()
            } else {
                vec![0; fh * fw * fc]
            },
            shared,
            build_seed: Some(self.seed),
            phase: Phase::NotReset,
            lives: -1,
            handshake,
        })
    }
}

impl GymEnv {
    /// Starts a worker for `task` (`gym:ALE/SpaceInvaders-v5`; the `gym:` prefix may be
    /// left out) and builds the environment, seeded with `seed`.
    pub fn new(task: &str, config: &AtariConfig, seed: u64) -> Result<GymEnv, GymError> {
        GymEnv::with_transport(task, config, seed, Transport::default())
    }

    /// [`GymEnv::new`] with a chosen frame transport (both give the same observations).
    pub fn with_transport(
        task: &str,
        config: &AtariConfig,
        seed: u64,
        transport: Transport,
    ) -> Result<GymEnv, GymError> {
        Starting::new(task, config, seed, transport)?.finish()
    }

    /// How this environment's frames travel.
    pub fn transport(&self) -> Transport {
        if self.shared.is_some() {
            Transport::SharedMemory
        } else {
            Transport::Pipe
        }
    }

    /// What the worker reported when it built the environment.
    pub fn handshake(&self) -> &Handshake {
        &self.handshake
    }

    /// The Gymnasium id (the task id without `gym:`).
    pub fn gym_id(&self) -> &str {
        &self.task[TASK_PREFIX.len()..]
    }

    /// ALE's names of the actions (`NOOP`, `FIRE`, …), when the environment has them.
    pub fn action_meanings(&self) -> Option<&[String]> {
        self.handshake.action_meanings.as_deref()
    }

    /// Lives left after the last reset or step (-1 when the environment does not say).
    pub fn lives(&self) -> i32 {
        self.lives
    }

    /// The worker's process id.
    pub fn worker_pid(&self) -> u32 {
        self.worker.pid()
    }

    /// Starts a new episode; `None` continues the random stream (the first time: the seed
    /// the environment was built with).
    pub fn try_reset(&mut self, seed: Option<u64>) -> Result<Observation, GymError> {
        self.send_reset(seed)?;
        self.recv_reset()
    }

    /// Applies one action.
    pub fn try_step(&mut self, action: Action) -> Result<Step, GymError> {
        self.send_step(action, false)?;
        Ok(self.recv_step()?.0)
    }

    pub(crate) fn send_reset(&mut self, seed: Option<u64>) -> Result<(), GymError> {
        // The build seed is used up by the first reset, whether or not it was given a seed.
        let build = self.build_seed.take();
        let seed = seed.or(build);
        self.worker.send(&protocol::reset_request(seed))
    }

    pub(crate) fn recv_reset(&mut self) -> Result<Observation, GymError> {
        self.worker.read_status()?;
        let mut head = [0u8; RESET_HEADER_LEN];
        self.worker.read_exact(&mut head)?;
        self.lives = i32::from_le_bytes(head);
        let obs = self.read_obs(0)?;
        self.phase = Phase::Running;
        Ok(obs)
    }

    /// Sends a step; with `autoreset` the worker also resets a finished episode in the same
    /// round trip.
    pub(crate) fn send_step(&mut self, action: Action, autoreset: bool) -> Result<(), GymError> {
        self.check_step(action)?;
        self.worker
            .send(&protocol::step_request(action as u32, autoreset))
    }

    /// The errors a step can be refused with before anything is sent.
    pub(crate) fn check_step(&self, action: Action) -> Result<(), GymError> {
        if self.phase != Phase::Running {
            return Err(GymError::NotReset {
                id: self.gym_id().into(),
            });
        }
        let n = self.handshake.n_actions;
        if action >= n {
            return Err(GymError::InvalidAction {
                id: self.gym_id().into(),
                action,
                n,
            });
        }
        Ok(())
    }

    /// The step's result and, after an autoreset, the first observation of the next episode.
    pub(crate) fn recv_step(&mut self) -> Result<(Step, Option<Observation>), GymError> {
        self.worker.read_status()?;
        let mut head = [0u8; STEP_HEADER_LEN];
        self.worker.read_exact(&mut head)?;
        let head = StepHeader::decode(&head);
        self.lives = head.lives;
        let reset = head.flags & FLAG_RESET != 0;
        // Shared memory: the frame is in slot 0, or after a reset the last one in slot 1 and
        // the new episode's first in slot 0. Pipe: they follow in that order.
        let step = Step {
            obs: self.read_obs(if reset { 1 } else { 0 })?,
            reward: head.reward,
            terminated: head.flags & FLAG_TERMINATED != 0,
            truncated: head.flags & FLAG_TRUNCATED != 0,
        };
        let next = if reset { Some(self.read_obs(0)?) } else { None };
        self.phase = match (step.done(), next.is_some()) {
            (false, _) | (true, true) => Phase::Running,
            (true, false) => Phase::Done,
        };
        Ok((step, next))
    }

    /// The next frame, from shared-memory `slot` or from the pipe, resized.
    fn read_obs(&mut self, slot: usize) -> Result<Observation, GymError> {
        let frame = match &self.shared {
            Some(shared) => shared.slot(slot),
            None => {
                self.worker.read_exact(&mut self.frame)?;
                &self.frame[..]
            }
        };
        let data = if self.to_gray {
            self.resize.apply(&rgb_to_gray(frame))
        } else {
            self.resize.apply(frame)
        };
        Ok(Observation::new(self.space.kind, self.space.shape, data))
    }
}

impl std::fmt::Debug for GymEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GymEnv")
            .field("task", &self.task)
            .field("pipeline", &self.handshake.pipeline)
            .field("space", &self.space)
            .field("actions", &self.handshake.n_actions)
            .finish()
    }
}

impl Env for GymEnv {
    fn id(&self) -> &str {
        &self.task
    }

    fn observation_space(&self) -> ObservationSpace {
        self.space
    }

    fn action_space(&self) -> ActionSpace {
        ActionSpace {
            n: self.handshake.n_actions,
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        Ok(self.try_reset(seed)?)
    }

    fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        Ok(self.try_step(action)?)
    }
}

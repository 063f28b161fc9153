//! The paper's four cases ([`PRESETS`]) and the two training sizes
//! ([`TrainingSize`]): what the preset buttons and the size switch load.

use nidapbc_core::design::Design;
use nidapbc_core::plant::System;
use nidapbc_core::train::config::TrainConfig;

/// One of the paper's four cases (SPEC §2 and §4 notes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preset {
    /// The name `load_preset` accepts.
    pub id: &'static str,
    /// Button text.
    pub label: &'static str,
    double: bool,
    j1_diagonal: f64,
}

pub const PRESETS: [Preset; 4] = [
    Preset {
        id: "pendulum_j1_neg0.5",
        label: "Pendulum, J1 = -0.5",
        double: false,
        j1_diagonal: -0.5,
    },
    Preset {
        id: "pendulum_j1_1.0",
        label: "Pendulum, J1 = 1.0",
        double: false,
        j1_diagonal: 1.0,
    },
    Preset {
        id: "double_pendulum_j1_neg0.5",
        label: "Double pendulum, J1 = diag(-0.5)",
        double: true,
        j1_diagonal: -0.5,
    },
    Preset {
        id: "double_pendulum_j1_1.0",
        label: "Double pendulum, J1 = diag(1.0), c = 0.15",
        double: true,
        j1_diagonal: 1.0,
    },
];

impl Preset {
    pub fn find(name: &str) -> Option<Preset> {
        PRESETS
            .iter()
            .find(|p| p.id.eq_ignore_ascii_case(name.trim()) || p.label == name)
            .copied()
    }

    /// System, design and training configuration of this case.
    pub fn settings(&self) -> (System, Design, TrainConfig) {
        let system = if self.double {
            System::double_pendulum()
        } else {
            System::pendulum()
        };
        let design = Design::paper_case(&system, self.j1_diagonal);
        let config = TrainConfig::default_for(&system);
        (system, design, config)
    }
}

/// How big the networks and the collocation set are: the shipped defaults
/// of the chosen optimiser (which pass SPEC §7, see README), or small enough to watch it learn in a
/// browser (a double-pendulum step at the defaults takes ~55 ms in wasm).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainingSize {
    Full,
    Quick,
}

impl TrainingSize {
    pub const QUICK_POINTS: usize = 256;
    pub const QUICK_HIDDEN: [usize; 3] = [20, 20, 20];

    /// `config` with this size's points and network widths.
    pub fn apply(self, system: &System, config: &TrainConfig) -> TrainConfig {
        let mut sized = config.clone();
        match self {
            TrainingSize::Full => {
                let full = TrainConfig::for_optimizer(system, config.schedule.optimizer);
                sized.points = full.points;
                sized.net.hidden = full.net.hidden;
            }
            TrainingSize::Quick => {
                sized.points = Self::QUICK_POINTS;
                sized.net.hidden = Self::QUICK_HIDDEN.to_vec();
            }
        }
        sized
    }

    /// Which size `config` is, if either.
    pub fn of(system: &System, config: &TrainConfig) -> Option<Self> {
        [TrainingSize::Full, TrainingSize::Quick]
            .into_iter()
            .find(|size| {
                let sized = size.apply(system, config);
                sized.points == config.points && sized.net.hidden == config.net.hidden
            })
    }
}

/// The underactuated plants of SPEC §9, beyond the paper: their buttons
/// open the explorer's underactuated mode (`crate::under`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnderPreset {
    /// The name in the link (`#system=inertia-wheel`).
    pub id: &'static str,
    /// Button text.
    pub label: &'static str,
    /// The shipped plant file it opens (plants/), by its short name.
    file: &'static str,
}

pub const UNDER_PRESETS: [UnderPreset; 4] = [
    UnderPreset {
        id: "inertia-wheel",
        label: "Inertia-wheel pendulum",
        file: "inertia_wheel",
    },
    UnderPreset {
        id: "ball-beam",
        label: "Ball and beam",
        file: "ball_beam",
    },
    UnderPreset {
        id: "cart-pole",
        label: "Cart-pole",
        file: "cart_pole",
    },
    UnderPreset {
        id: "acrobot",
        label: "Acrobot",
        file: "acrobot",
    },
];

impl UnderPreset {
    pub fn find(name: &str) -> Option<UnderPreset> {
        let name = name.trim();
        UNDER_PRESETS
            .iter()
            .find(|p| p.id.eq_ignore_ascii_case(name) || p.label == name)
            .copied()
    }

    /// The plant at its default parameters (a shipped file that would
    /// not load falls back to the wheel; the core's tests load each one).
    pub fn plant(&self) -> nidapbc_core::under::plant::UnderPlant {
        use nidapbc_core::under::plant::UnderPlant;
        nidapbc_core::plant_file::shipped(self.file)
            .and_then(|file| UnderPlant::from_file(file).ok())
            .unwrap_or_else(UnderPlant::inertia_wheel)
    }

    /// The preset a link fragment (with or without `#`) names with
    /// `system=…`; `Ok(None)` when it names none.
    pub fn from_fragment(fragment: &str) -> Result<Option<UnderPreset>, String> {
        let fragment = fragment.trim_start_matches('#');
        let Some(name) = fragment.strip_prefix("system=") else {
            return Ok(None);
        };
        Self::find(name).map(Some).ok_or_else(|| {
            let known: Vec<&str> = UNDER_PRESETS.iter().map(|p| p.id).collect();
            format!(
                "the link names the system '{name}', but the explorer knows {}",
                known.join(" and ")
            )
        })
    }
}

//! Which family of plants the explorer shows ([`ActiveMode`]: the one
//! switch, which `layout::panel_ui` reads to draw the active mode's
//! panels, in the spirit of egui_demo_lib's `Demo`/`View`), and how the
//! last frame arranged them. The paper's plants keep their session in the
//! state; an underactuated plant brings its own ([`UnderExplorer`]) while
//! the paper's waits.

use crate::under::UnderExplorer;

/// The plants on screen.
#[derive(Default)]
pub enum ActiveMode {
    /// The paper's fully actuated plants (the state's own session).
    #[default]
    Paper,
    /// An underactuated plant, with its own session.
    Under(Box<UnderExplorer>),
}

impl ActiveMode {
    pub fn under(&self) -> Option<&UnderExplorer> {
        match self {
            ActiveMode::Under(under) => Some(under),
            ActiveMode::Paper => None,
        }
    }

    pub fn under_mut(&mut self) -> Option<&mut UnderExplorer> {
        match self {
            ActiveMode::Under(under) => Some(under),
            ActiveMode::Paper => None,
        }
    }

    /// The mode's name for the status JSON.
    pub fn name(&self) -> &'static str {
        match self {
            ActiveMode::Paper => "paper",
            ActiveMode::Under(_) => "underactuated",
        }
    }
}

/// How the panels are arranged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Arrangement {
    #[default]
    SideBySide,
    Stacked,
}

impl Arrangement {
    /// Below this width (logical points) the panels stack: side panels of
    /// 300 and 340 points leave too little of a 1000-point window for maps.
    pub const SIDE_BY_SIDE_MIN_WIDTH: f32 = 1000.0;

    /// The arrangement for a window `width` points wide.
    pub fn for_width(width: f32) -> Self {
        if width >= Self::SIDE_BY_SIDE_MIN_WIDTH {
            Arrangement::SideBySide
        } else {
            Arrangement::Stacked
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Arrangement::SideBySide => "side_by_side",
            Arrangement::Stacked => "stacked",
        }
    }
}

//! [`ClothDriver`]: the one stepping interface for every way the clothing moves (DESIGN.md,
//! "Stage 2 seams"). A driver holds a cloth state and advances it by one frame against a body
//! frame pair and the pinned vertices' next positions. Implemented by the implicit solver
//! ([`ClothSimulator`]) and the cloth GNN ([`crate::cloth::gnn::GnnDriver`]).

use crate::Result;
use crate::cloth::gnn::driver::GnnFrameReport;
use crate::cloth::solver::{BodyStep, ClothSimulator, FrameReport};
use glam::DVec3;
use serde::Serialize;

/// The body at one frame.
#[derive(Debug, Clone, Copy)]
pub struct BodyFrame<'a> {
    pub faces: &'a [[usize; 3]],
    pub positions: &'a [DVec3],
}

/// What one frame of a driver did.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum DriverReport {
    Solver(FrameReport),
    Gnn(GnnFrameReport),
}

impl DriverReport {
    /// Wall-clock seconds of the frame.
    pub fn seconds(&self) -> f64 {
        match self {
            DriverReport::Solver(r) => r.seconds,
            DriverReport::Gnn(r) => r.seconds,
        }
    }

    /// Whether the frame reached its goal (the solver's tolerance; always true for the GNN).
    pub fn converged(&self) -> bool {
        match self {
            DriverReport::Solver(r) => r.converged,
            DriverReport::Gnn(_) => true,
        }
    }

    /// A short progress-bar message.
    pub fn summary(&self) -> String {
        match self {
            DriverReport::Solver(r) => format!(
                "newton {:?} |∇E| {:.2e} N",
                r.newton_iterations, r.gradient_norm
            ),
            DriverReport::Gnn(r) => format!(
                "body edges {} max |a| {:.2e} m/frame²",
                r.body_edges, r.max_acceleration
            ),
        }
    }
}

/// Advances a cloth state frame by frame.
pub trait ClothDriver {
    /// `"solver"` or `"gnn"`.
    fn name(&self) -> &'static str;
    /// Current cloth positions.
    fn positions(&self) -> &[DVec3];
    /// Pinned vertices (they follow their targets).
    fn pinned(&self) -> &[usize];
    /// Prepares frame 0 against the body's first frame and the pins' first positions, before any
    /// [`Self::step`]; may move the cloth (the GNN's warm start) and then reports what it did.
    fn start(
        &mut self,
        body: Option<BodyFrame<'_>>,
        pins: Option<&[DVec3]>,
    ) -> Result<Option<DriverReport>>;
    /// Advances one frame: `body` is the body at this frame and the next, `pin_targets` the
    /// pinned vertices' next positions in [`Self::pinned`] order (`None`: they stay).
    fn step(
        &mut self,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
    ) -> Result<DriverReport>;
}

impl ClothDriver for ClothSimulator {
    fn name(&self) -> &'static str {
        "solver"
    }

    fn positions(&self) -> &[DVec3] {
        ClothSimulator::positions(self)
    }

    fn pinned(&self) -> &[usize] {
        ClothSimulator::pinned(self)
    }

    /// The solver starts from the rest state as it is.
    fn start(
        &mut self,
        _body: Option<BodyFrame<'_>>,
        _pins: Option<&[DVec3]>,
    ) -> Result<Option<DriverReport>> {
        Ok(None)
    }

    fn step(
        &mut self,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
    ) -> Result<DriverReport> {
        ClothSimulator::step(self, body, pin_targets).map(DriverReport::Solver)
    }
}

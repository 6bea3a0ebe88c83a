//! The borrowed models one filter step runs against, gathered in one struct (as rapier passes context structs of
//! borrowed fields), and [`NoDual`], the type of "no dual sampler", which has no values.

use crate::model::{BackwardMotion, DualSampler, MotionDensity, MotionModel, Proposal, SensorModel};
use crate::rng::Rng;
use mcl_geometry::{Pose2, PoseBox};
use std::convert::Infallible;
use std::marker::PhantomData;

/// What a step needs besides the action and the reading: the models, a uniform proposal over the state space
/// (recovery and random samples, the prior density of sensor-reset samples, re-initialisation), and the root box of
/// belief trees and KLD bins (usually the map's bounding box × [−π, π]).
///
/// [`StepContext::new`] is enough for regular MCL and the random-sample baselines. [`StepContext::with_dual`] adds a
/// dual sampler together with the motion model's [`MotionDensity`] and [`BackwardMotion`] (every dual approach);
/// [`StepContext::with_dual_sampler`] adds only the sampler, for motion models without them (dual approach 2 and
/// sensor resetting; a step with approach 1 or 3 is then refused).
pub struct StepContext<'a, M: MotionModel, S, D, U> {
    /// p(x′ | x, a).
    pub motion: &'a M,
    /// The motion model's closed-form density, when the context has it (dual approach 1).
    pub motion_density: Option<&'a dyn MotionDensity<Action = M::Action>>,
    /// The motion model's backward sampler, when the context has it (dual approach 3).
    pub backward_motion: Option<&'a dyn BackwardMotion<Action = M::Action>>,
    /// p(o | x).
    pub sensor: &'a S,
    /// q̄(x | o), for the dual and mixture filters and sensor resetting.
    pub dual: Option<&'a D>,
    /// The uniform proposal over the state space, u(x).
    pub uniform: &'a U,
    /// The box belief trees and KLD bins cover.
    pub root: PoseBox,
}

impl<'a, M, S, U> StepContext<'a, M, S, NoDual<S::Reading>, U>
where
    M: MotionModel,
    S: SensorModel,
    U: Proposal,
{
    /// A context without a dual sampler (enough for MCL and the random-sample baselines).
    pub fn new(motion: &'a M, sensor: &'a S, uniform: &'a U, root: PoseBox) -> Self {
        Self { motion, motion_density: None, backward_motion: None, sensor, dual: None, uniform, root }
    }
}

impl<'a, M: MotionModel, S, D, U> StepContext<'a, M, S, D, U> {
    /// The same context with a dual sampler, for every dual approach: the motion model's density and backward
    /// sampler come with it.
    pub fn with_dual<D2>(self, dual: &'a D2) -> StepContext<'a, M, S, D2, U>
    where
        M: MotionDensity + BackwardMotion,
    {
        let motion: &'a M = self.motion;
        StepContext { motion_density: Some(motion), backward_motion: Some(motion), ..self.with_dual_sampler(dual) }
    }

    /// The same context with a dual sampler but without the motion model's density and backward sampler: dual
    /// approach 2 and sensor resetting run; approaches 1 and 3 are refused with
    /// [`crate::StepError::MissingDualMotion`].
    pub fn with_dual_sampler<D2>(self, dual: &'a D2) -> StepContext<'a, M, S, D2, U> {
        StepContext {
            motion: self.motion,
            motion_density: self.motion_density,
            backward_motion: self.backward_motion,
            sensor: self.sensor,
            dual: Some(dual),
            uniform: self.uniform,
            root: self.root,
        }
    }
}

impl<M: MotionModel, S, D, U> Clone for StepContext<'_, M, S, D, U> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<M: MotionModel, S, D, U> Copy for StepContext<'_, M, S, D, U> {}

/// The dual sampler of a context without one ([`StepContext::new`]): a type with no values, so none of its methods
/// can ever be called.
pub enum NoDual<R> {
    #[doc(hidden)]
    Never(Infallible, PhantomData<fn(&R)>),
}

impl<R: Sync> DualSampler for NoDual<R> {
    type Reading = R;
    type Prepared = Infallible;

    fn prepare(&self, _reading: &R) -> Option<Infallible> {
        match *self {
            NoDual::Never(never, _) => match never {},
        }
    }

    fn sample(&self, prepared: &Infallible, _rng: &mut Rng) -> Pose2 {
        match *prepared {}
    }

    fn log_density(&self, prepared: &Infallible, _pose: &Pose2) -> Option<f64> {
        match *prepared {}
    }
}

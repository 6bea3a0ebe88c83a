//! [`Either`]: one of two models chosen at run time (a laser's beam model or its likelihood field, a grid or a pool
//! sampler), as one model. Each trait is implemented for `Either<L, R>` whenever both sides implement it for the
//! same reading or action, so a program that picks its model from a parameter file needs no dispatch code of its
//! own.
//!
//! A reading prepared by one side can only be evaluated by that side: the prepared value is an `Either` too, and
//! giving the model a value prepared by a model of the other side is a programming error, which panics with a
//! message rather than producing a likelihood that would look like data.

use crate::model::{BackwardMotion, DualSampler, MotionDensity, MotionModel, Proposal, SensorModel};
use crate::particles::{Poses, PosesMut};
use crate::rng::Rng;
use mcl_geometry::Pose2;

/// One of two values: `Left(L)` or `Right(R)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Either<L, R> {
    /// The first kind.
    Left(L),
    /// The second kind.
    Right(R),
}

const MISMATCH: &str = "a value prepared by the other side of an Either was passed to this side";

impl<L, R> Either<L, R> {
    /// The value as references.
    pub fn as_ref(&self) -> Either<&L, &R> {
        match self {
            Either::Left(l) => Either::Left(l),
            Either::Right(r) => Either::Right(r),
        }
    }

    /// Applies `f` to the left value or `g` to the right one.
    pub fn either<T>(&self, f: impl FnOnce(&L) -> T, g: impl FnOnce(&R) -> T) -> T {
        match self {
            Either::Left(l) => f(l),
            Either::Right(r) => g(r),
        }
    }
}

impl<L, R> SensorModel for Either<L, R>
where
    L: SensorModel,
    R: SensorModel<Reading = L::Reading>,
{
    type Reading = L::Reading;
    type Prepared = Either<L::Prepared, R::Prepared>;

    fn prepare(&self, reading: &Self::Reading) -> Self::Prepared {
        match self {
            Either::Left(m) => Either::Left(m.prepare(reading)),
            Either::Right(m) => Either::Right(m.prepare(reading)),
        }
    }

    fn log_likelihoods(&self, prepared: &Self::Prepared, poses: Poses<'_>, out: &mut [f64]) {
        match (self, prepared) {
            (Either::Left(m), Either::Left(p)) => m.log_likelihoods(p, poses, out),
            (Either::Right(m), Either::Right(p)) => m.log_likelihoods(p, poses, out),
            _ => panic!("{MISMATCH}"),
        }
    }
}

impl<L, R> DualSampler for Either<L, R>
where
    L: DualSampler,
    R: DualSampler<Reading = L::Reading>,
{
    type Reading = L::Reading;
    type Prepared = Either<L::Prepared, R::Prepared>;

    fn prepare(&self, reading: &Self::Reading) -> Option<Self::Prepared> {
        match self {
            Either::Left(d) => d.prepare(reading).map(Either::Left),
            Either::Right(d) => d.prepare(reading).map(Either::Right),
        }
    }

    fn sample(&self, prepared: &Self::Prepared, rng: &mut Rng) -> Pose2 {
        match (self, prepared) {
            (Either::Left(d), Either::Left(p)) => d.sample(p, rng),
            (Either::Right(d), Either::Right(p)) => d.sample(p, rng),
            _ => panic!("{MISMATCH}"),
        }
    }

    fn log_density(&self, prepared: &Self::Prepared, pose: &Pose2) -> Option<f64> {
        match (self, prepared) {
            (Either::Left(d), Either::Left(p)) => d.log_density(p, pose),
            (Either::Right(d), Either::Right(p)) => d.log_density(p, pose),
            _ => panic!("{MISMATCH}"),
        }
    }
}

impl<L, R> MotionModel for Either<L, R>
where
    L: MotionModel,
    R: MotionModel<Action = L::Action>,
{
    type Action = L::Action;

    fn sample(&self, action: &Self::Action, poses: PosesMut<'_>, rng: &mut Rng) {
        match self {
            Either::Left(m) => m.sample(action, poses, rng),
            Either::Right(m) => m.sample(action, poses, rng),
        }
    }
}

impl<L, R> MotionDensity for Either<L, R>
where
    L: MotionDensity,
    R: MotionDensity<Action = L::Action>,
{
    fn log_density(&self, to: &Pose2, from: &Pose2, action: &Self::Action) -> f64 {
        self.either(|m| m.log_density(to, from, action), |m| m.log_density(to, from, action))
    }
}

impl<L, R> BackwardMotion for Either<L, R>
where
    L: BackwardMotion,
    R: BackwardMotion<Action = L::Action>,
{
    fn sample_backward(&self, to: &Pose2, action: &Self::Action, rng: &mut Rng) -> Pose2 {
        match self {
            Either::Left(m) => m.sample_backward(to, action, rng),
            Either::Right(m) => m.sample_backward(to, action, rng),
        }
    }

    fn sample_backward_batch(&self, action: &Self::Action, to: Poses<'_>, from: PosesMut<'_>, rng: &mut Rng) {
        match self {
            Either::Left(m) => m.sample_backward_batch(action, to, from, rng),
            Either::Right(m) => m.sample_backward_batch(action, to, from, rng),
        }
    }
}

impl<L: Proposal, R: Proposal> Proposal for Either<L, R> {
    fn sample(&self, rng: &mut Rng) -> Pose2 {
        match self {
            Either::Left(p) => p.sample(rng),
            Either::Right(p) => p.sample(rng),
        }
    }

    fn log_density(&self, pose: &Pose2) -> f64 {
        self.either(|p| p.log_density(pose), |p| p.log_density(pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::proposal::{GaussianProposal, UniformBox};
    use crate::rng::seeded;
    use crate::toy::{ToyDual, ToyMotion, ToySensor};
    use mcl_geometry::PoseBox;

    #[test]
    fn each_side_behaves_as_the_model_it_holds() {
        let narrow = ToySensor::new([0.1, 0.1, 0.1]).unwrap();
        let wide = ToySensor::new([1.0, 1.0, 1.0]).unwrap();
        let reading = [1.0, 2.0, 0.5];
        let poses = ([1.0, 1.5], [2.0, 2.5], [0.5, 0.0]);
        let eval = |m: &dyn Fn(&mut [f64])| {
            let mut out = [0.0; 2];
            m(&mut out);
            out
        };
        for (either, direct) in [
            (Either::<ToySensor, ToySensor>::Left(narrow), narrow),
            (Either::<ToySensor, ToySensor>::Right(wide), wide),
        ] {
            let p = either.prepare(&reading);
            let a = eval(&|o| either.log_likelihoods(&p, Poses::new(&poses.0, &poses.1, &poses.2), o));
            let q = direct.prepare(&reading);
            let b = eval(&|o| direct.log_likelihoods(&q, Poses::new(&poses.0, &poses.1, &poses.2), o));
            assert_eq!(a, b);
        }

        let dual: Either<ToyDual, ToyDual> = Either::Right(ToyDual::new([0.2, 0.2, 0.1]).unwrap());
        let direct = ToyDual::new([0.2, 0.2, 0.1]).unwrap();
        let (pe, pd) = (dual.prepare(&reading).unwrap(), direct.prepare(&reading).unwrap());
        let (x, y) = (dual.sample(&pe, &mut seeded(3)), direct.sample(&pd, &mut seeded(3)));
        assert_eq!(x, y);
        assert_eq!(dual.log_density(&pe, &x), direct.log_density(&pd, &x));

        let motion: Either<ToyMotion, ToyMotion> = Either::Left(ToyMotion::new([0.1, 0.1, 0.05]).unwrap());
        let direct = ToyMotion::new([0.1, 0.1, 0.05]).unwrap();
        let (a, b) = (Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.3, 0.1, 0.1));
        let u = [0.3, 0.1, 0.1];
        assert_eq!(motion.log_density(&b, &a, &u), direct.log_density(&b, &a, &u));
        assert_eq!(motion.sample_backward(&b, &u, &mut seeded(4)), direct.sample_backward(&b, &u, &mut seeded(4)));

        let boxed = UniformBox::new(PoseBox::planar(0.0, 2.0, 0.0, 2.0)).unwrap();
        let gauss = GaussianProposal::new(Pose2::new(1.0, 1.0, 0.0), [0.5, 0.5, 0.5]).unwrap();
        let e: Either<UniformBox, GaussianProposal> = Either::Right(gauss);
        assert_eq!(e.log_density(&a), gauss.log_density(&a));
        assert_eq!(Either::<UniformBox, GaussianProposal>::Left(boxed).log_density(&a), boxed.log_density(&a));
    }

    #[test]
    fn a_reading_prepared_by_the_other_side_is_refused() {
        let left: Either<ToySensor, ToySensor> = Either::Left(ToySensor::new([0.1, 0.1, 0.1]).unwrap());
        let right: Either<ToySensor, ToySensor> = Either::Right(ToySensor::new([0.1, 0.1, 0.1]).unwrap());
        let p = right.prepare(&[0.0, 0.0, 0.0]);
        let caught = std::panic::catch_unwind(|| {
            let mut out = [0.0];
            left.log_likelihoods(&p, Poses::new(&[0.0], &[0.0], &[0.0]), &mut out);
        });
        assert!(caught.is_err(), "mixing the sides must not give a likelihood");
    }
}

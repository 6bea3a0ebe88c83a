//! How algorithms are named in figures and summaries: one place for every experiment.

use mcl_filter::Algorithm;

/// The name of an algorithm in figures and tables (the command-line name is [`Algorithm::name`]).
pub fn algorithm_label(a: Algorithm) -> &'static str {
    match a {
        Algorithm::Mcl => "MCL",
        Algorithm::Dual => "dual MCL",
        Algorithm::Dual1 => "dual MCL (approach 1)",
        Algorithm::Dual2 => "dual MCL (approach 2)",
        Algorithm::Mixture => "Mixture-MCL",
        Algorithm::Mixture2 => "Mixture-MCL (approach 2)",
        Algorithm::McLRandom => "MCL + random samples",
        Algorithm::Augmented => "Augmented MCL",
        Algorithm::SensorResetting => "Sensor Resetting",
        Algorithm::Kld => "KLD-sampling MCL",
    }
}

/// Serialises an algorithm by its command-line name (for configurations and manifests).
pub fn ser_algorithm<S: serde::Serializer>(a: &Algorithm, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(a.name())
}

/// Serialises algorithms by their command-line names.
pub fn ser_algorithms<S: serde::Serializer>(a: &[Algorithm], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(a.iter().map(|a| a.name()))
}

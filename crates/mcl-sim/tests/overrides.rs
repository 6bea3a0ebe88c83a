//! `--filter KEY=VALUE` overrides of the experiments' filter parameters.

use mcl_filter::{Algorithm, FilterParams};
use mcl_sim::experiments::common::apply_overrides;

#[test]
fn overrides_reach_nested_fields_and_refuse_unknown_ones() {
    let base = FilterParams::default();
    let p = apply_overrides(
        &base,
        &["mixing_ratio=0.05".to_string(), "tree.min_leaf_count=3".to_string(), "algorithm=mixture".into()],
    )
    .unwrap();
    assert_eq!(p.mixing_ratio, 0.05);
    assert_eq!(p.tree.min_leaf_count, 3);
    assert_eq!(p.algorithm, Algorithm::Mixture);
    assert!(apply_overrides(&base, &["no_such_key=1".to_string()]).is_err());
    assert!(apply_overrides(&base, &["mixing_ratio=abc".to_string()]).is_err());
    assert!(apply_overrides(&base, &["mixing_ratio".to_string()]).is_err());
    let c = apply_overrides(&base, &[r#"dual_weighting={"constant":{"log_c":3.0}}"#.to_string()]).unwrap();
    assert_eq!(c.dual_weighting, mcl_filter::DualWeighting::Constant { log_c: 3.0 });
}

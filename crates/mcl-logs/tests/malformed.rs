//! Malformed inputs: each case is one short input and the exact message of the error it must give, which names the
//! input, the line and the field.

use mcl_logs::{
    CarmenConfig, CmuConfig, LogErrorKind, TimeOrderPolicy, TimestampSource, parse_carmen, parse_cmu, parse_join_table,
    parse_map_alignments, parse_relations, parse_trajectory, parse_tum,
};

/// The nine fields after the ranges of a `FLASER` line: two poses, ipc timestamp, host, logger timestamp.
const T: &str = "0 0 0 0 0 0 1 h 1";

fn carmen_msg(input: &str, config: &CarmenConfig) -> String {
    match parse_carmen(input.as_bytes(), "case.log", config) {
        Ok(log) => format!("parsed: {} events", log.events.len()),
        Err(e) => e.to_string(),
    }
}

/// Parses `input` as CARMEN with the default configuration and compares the error message.
fn check(input: &str, expected: &str) {
    check_with(&CarmenConfig::default(), input, expected);
}

fn check_with(config: &CarmenConfig, input: &str, expected: &str) {
    assert_eq!(carmen_msg(input, config), expected, "input: {input:?}");
}

#[test]
fn flaser_cases() {
    check(
        &format!("FLASER 3 1 2 3 4 {T}"),
        "case.log:1: field 'num_readings': the beam count says 3 but the line holds 4 range values",
    );
    check(
        &format!("FLASER 3 1 2 {T}"),
        "case.log:1: field 'num_readings': the beam count says 3 but the line holds 2 range values",
    );
    check(&format!("FLASER 3 1.0 abc 2.0 {T}"), "case.log:1: field 'range[1]': `abc` is not a number");
    check(&format!("FLASER 3 1 NaN 2 {T}"), "case.log:1: field 'range[1]': range is NaN");
    check(&format!("FLASER 3 1 2 nan {T}"), "case.log:1: field 'range[2]': range is NaN");
    check(&format!("FLASER 3 -0.5 1 2 {T}"), "case.log:1: field 'range[0]': range -0.5 is negative");
    check(&format!("FLASER 3 1 -inf 2 {T}"), "case.log:1: field 'range[1]': range -inf is negative");
    check(&format!("FLASER 3 1 1,5 2 {T}"), "case.log:1: field 'range[1]': `1,5` is not a number");
    check("FLASER 3 1 2 3 0 0 0", "case.log:1: the line ends after 8 fields, 14 expected (truncated line?)");
    check(
        "FLASER 20 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15",
        "case.log:1: the line ends after 17 fields, 31 expected (truncated line?)",
    );
    check("FLASER", "case.log:1: the line ends after 1 fields, 11 expected (truncated line?)");
    check("FLASER 3.5 1 2 3", "case.log:1: field 'num_readings': `3.5` is not a non-negative integer");
    check("FLASER -3 1 2 3", "case.log:1: field 'num_readings': `-3` is not a non-negative integer");
    check(&format!("FLASER 0 {T}"), "case.log:1: field 'num_readings': a scan needs at least one beam");
    check(
        "FLASER 18446744073709551615 1 2",
        "case.log:1: the line ends after 4 fields, 18446744073709551615 expected (truncated line?)",
    );
    check("FLASER 3 1 2 3 0 x 0 0 0 0 1 h 1", "case.log:1: field 'y': `x` is not a number");
    check("FLASER 3 1 2 3 0 0 0 0 0 inf 1 h 1", "case.log:1: field 'odom_theta': value inf is not finite");
    check("FLASER 3 1 2 3 0 0 0 0 0 0 t h 1", "case.log:1: field 'ipc_timestamp': `t` is not a number");
    check("FLASER 3 1 2 3 0 0 0 0 0 0 1 h NaN", "case.log:1: field 'logger_timestamp': value NaN is not finite");
}

#[test]
fn line_numbers_count_comments_blank_and_skipped_lines() {
    check(
        &format!("# header\n\nSYNC 1 2\nFLASER 3 1 2 3 {T}\nFLASER 3 1 x 3 {T}\n"),
        "case.log:5: field 'range[1]': `x` is not a number",
    );
    check(
        &format!("FLASER 3 1 2 3 {T}\r\nFLASER 3 1 2 {T}\r\n"),
        "case.log:2: field 'num_readings': the beam count says 3 but the line holds 2 range values",
    );
}

#[test]
fn timestamps_going_backwards() {
    // Two units of the last digit back (one unit could be rounding of times a fraction of a unit apart).
    let back = "ODOM 0 0 0 0 0 0 3 h 9\nODOM 0 0 0 0 0 0 1 h 10\n";
    let strict = CarmenConfig { time_order: TimeOrderPolicy::Error, ..CarmenConfig::default() };
    check_with(
        &strict,
        back,
        "case.log:2: field 'ipc_timestamp': timestamp 1 is earlier than the previous message's 3",
    );
    // The logger clock of the same lines runs forward.
    let logger = CarmenConfig { timestamp: TimestampSource::Logger, ..strict.clone() };
    check_with(&logger, back, "parsed: 2 events");
    // Equal timestamps are not a reversal (the corrected logs' 6 significant digits make many equal).
    check_with(&strict, "ODOM 0 0 0 0 0 0 1.13486e+09 h 0\nODOM 0 0 0 0 0 0 1134860000 h 0\n", "parsed: 2 events");
    // Warn (the default) reads on and reports.
    let log = parse_carmen(back.as_bytes(), "case.log", &CarmenConfig::default()).unwrap();
    assert_eq!(log.summary.n_time_reversals, 1);
    assert_eq!((log.summary.time_reversals[0].line, log.summary.time_reversals[0].current), (2, 1.0));
    assert!(!log.is_time_ordered());
    // Sort reorders.
    let sort = CarmenConfig { time_order: TimeOrderPolicy::Sort, ..CarmenConfig::default() };
    let log = parse_carmen(back.as_bytes(), "case.log", &sort).unwrap();
    assert!(log.summary.sorted && log.is_time_ordered());
    assert_eq!(log.events[0].timestamp(), 1.0);
}

#[test]
fn odom_and_param_cases() {
    check(
        "FLASER 1 1 1e308 1e308 0 -1e308 -1e308 0 1 h 1",
        "case.log:1: the laser's offset from the robot pose is not finite",
    );
    check("ODOM 1 2 3", "case.log:1: the line ends after 4 fields, 10 expected (truncated line?)");
    check("ODOM 1 2 3 0 0 0 1 h 1 extra", "case.log:1: the line has 11 fields, 10 expected");
    check("ODOM 1 2 3 fast 0 0 1 h 1", "case.log:1: field 'tv': `fast` is not a number");
    check("ODOM 1 2 inf 0 0 0 1 h 1", "case.log:1: field 'theta': value inf is not finite");
    check("PARAM robot_length", "case.log:1: the line ends after 2 fields, 3 expected (truncated line?)");
}

/// A well-formed `ROBOTLASER1` line with the given ranges and remissions.
fn robotlaser(max_range: &str, n: &str, ranges: &str, m: &str, rem: &str) -> String {
    format!("ROBOTLASER1 0 -1.5 3 1.5 {max_range} 0.01 0 {n} {ranges} {m} {rem} 1.0 0 0 0.9 0 0 0 0 0 0 0 5.0 h 5.0")
}

#[test]
fn robotlaser1_cases() {
    check(&robotlaser("30", "3", "1 2 3", "0", ""), "parsed: 1 events");
    check(&robotlaser("30", "3", "1 2 3", "2", "7 8"), "parsed: 1 events");
    check(
        &robotlaser("30", "3", "1 2 3", "2", "7"),
        "case.log:1: the line ends after 28 fields, 29 expected (truncated line?)",
    );
    check(&robotlaser("30", "3", "1 2 3", "0", "9"), "case.log:1: the line has 28 fields, 27 expected");
    check(
        &robotlaser("30", "4", "1 2 3", "0", ""),
        "case.log:1: field 'num_remissions': `1.0` is not a non-negative integer",
    );
    check(&robotlaser("30", "3", "1 -2 3", "0", ""), "case.log:1: field 'range[1]': range -2 is negative");
    check(&robotlaser("30", "3", "1 -1e300 3", "0", ""), "case.log:1: field 'range[1]': range -1e300 is negative");
    check(&robotlaser("30", "3", "1 2 3", "1", "bright"), "case.log:1: field 'remission[0]': `bright` is not a number");
    check(&robotlaser("0", "3", "1 2 3", "0", ""), "case.log:1: field 'maximum_range': 0 is not > 0");
    check(&robotlaser("30", "0", "", "0", ""), "case.log:1: field 'num_readings': a scan needs at least one beam");
    for res in ["0", "-0.01"] {
        let line = robotlaser("30", "3", "1 2 3", "0", "").replacen(" 1.5 30 ", &format!(" {res} 30 "), 1);
        let v = res.parse::<f64>().unwrap();
        let why = "(the beams of a scan run counter-clockwise, one increment apart)";
        check(&line, &format!("case.log:1: field 'angular_resolution': {v} is not > 0 {why}"));
    }
    check("ROBOTLASER1 0 -1.5 3", "case.log:1: the line ends after 4 fields, 24 expected (truncated line?)");
    check(
        "ROBOTLASER1 0 -1.5 3 1.5 30 0.01 0 5 1 2",
        "case.log:1: the line ends after 11 fields, 29 expected (truncated line?)",
    );
}

#[test]
fn robotlaser1_values() {
    let text = robotlaser("2.5", "3", "1 2.5 inf", "0", "");
    let log = parse_carmen(text.as_bytes(), "r.log", &CarmenConfig::default()).unwrap();
    let scan = log.scans().next().unwrap();
    // Readings at or above the message's maximum range are "no return"; the scan keeps that range.
    assert_eq!(scan.ranges, vec![1.0, f64::INFINITY, f64::INFINITY]);
    assert_eq!((scan.angle_min, scan.angle_increment, scan.max_range), (-1.5, 1.5, 2.5));
    // Laser pose (1, 0, 0) and robot pose (0.9, 0, 0): the laser is 0.1 m ahead.
    assert!((scan.laser_pose_in_robot.x - 0.1).abs() < 1e-12 && scan.laser_pose_in_robot.y == 0.0);
    assert_eq!(scan.odom_pose.x, 0.9);
    assert_eq!(scan.timestamp, 5.0);
}

#[test]
fn unknown_messages_are_skipped_and_counted() {
    let text = format!("RAWLASER1 1 2 3\nNEFF 15\nNEFF 14.8\nFLASER 3 1 2 3 {T}\nrobotlaser1 x\n");
    let log = parse_carmen(text.as_bytes(), "s.log", &CarmenConfig::default()).unwrap();
    assert_eq!(log.summary.n_laser, 1);
    assert_eq!(log.summary.n_skipped(), 4);
    assert_eq!(log.summary.skipped.get("NEFF"), Some(&2));
    assert_eq!(log.summary.skipped.get("robotlaser1"), Some(&1), "message names are case-sensitive");
}

#[test]
fn infinite_readings_are_no_return() {
    let text = format!("FLASER 3 inf 81.91 81.83 {T}\nFLASER 3 +Infinity 81.82 0 {T}\n");
    let log = parse_carmen(text.as_bytes(), "i.log", &CarmenConfig::default()).unwrap();
    let scans: Vec<_> = log.scans().collect();
    assert_eq!(scans[0].ranges, vec![f64::INFINITY; 3]);
    assert_eq!(scans[1].ranges, vec![f64::INFINITY, 81.82, 0.0]);
    assert_eq!(scans[1].max_range, 81.83);
}

#[test]
fn non_utf8_and_bad_config() {
    let err =
        parse_carmen(&b"ODOM 0 0 0 0 0 0 1 h 1\nODOM \xff\n"[..], "bin.log", &CarmenConfig::default()).unwrap_err();
    assert_eq!(err.to_string(), "bin.log:2: the line is not UTF-8 text");
    let bad = CarmenConfig { max_range: -1.0, ..CarmenConfig::default() };
    let err = parse_carmen(&b""[..], "x", &bad).unwrap_err();
    assert!(matches!(err.kind, LogErrorKind::Config(_)), "{err}");
}

fn cmu_msg(input: &str) -> String {
    match parse_cmu(input.as_bytes(), "wean.log", &CmuConfig::default()) {
        Ok(log) => format!("parsed: {} events", log.events.len()),
        Err(e) => e.to_string(),
    }
}

/// An `L` record with `n` ranges of value `r` (cm) and a closing timestamp.
fn l_record(n: usize, r: &str) -> String {
    let ranges = vec![r; n].join(" ");
    format!("L 100 200 0.5 121.94 211.99 0.5 {ranges} 3.25")
}

#[test]
fn cmu_cases() {
    let cases: Vec<(String, &str)> = vec![
        (l_record(180, "100"), "parsed: 1 events"),
        (
            l_record(179, "100"),
            "wean.log:1: field 'ranges': the beam count says 180 but the line holds 179 range values",
        ),
        (
            l_record(181, "100"),
            "wean.log:1: field 'ranges': the beam count says 180 but the line holds 181 range values",
        ),
        (
            "L 100 200 0.5 121.94 211.99 0.5 66 66 66".to_owned(),
            "wean.log:1: the line ends after 10 fields, 188 expected (truncated line?)",
        ),
        (l_record(180, "-5"), "wean.log:1: field 'range[0]': range -5 is negative"),
        (l_record(180, "NaN"), "wean.log:1: field 'range[0]': range is NaN"),
        ("O 1 2 3".to_owned(), "wean.log:1: the line ends after 4 fields, 5 expected (truncated line?)"),
        ("O 1 2 3 4 5".to_owned(), "wean.log:1: the line has 6 fields, 5 expected"),
        ("O 1 two 3 4".to_owned(), "wean.log:1: field 'y': `two` is not a number"),
        ("O 1 2 3 0.5\n# c\nO 1 2 3 0.25".to_owned(), "parsed: 2 events"),
    ];
    for (input, expected) in &cases {
        assert_eq!(cmu_msg(input), *expected, "input: {input:?}");
    }
}

#[test]
fn cmu_units_and_offset() {
    let log =
        parse_cmu(l_record(180, "8191").replace(" 8191 3.25", " 250 3.25").as_bytes(), "w", &CmuConfig::default())
            .unwrap();
    let scan = log.scans().next().unwrap();
    assert_eq!(scan.n_no_return(), 179);
    assert!((scan.ranges[179] - 2.5).abs() < 1e-12);
    assert!((scan.odom_pose.x - 1.0).abs() < 1e-12 && (scan.odom_pose.y - 2.0).abs() < 1e-12);
    // (121.94, 211.99) is about 25 cm ahead of (100, 200) along heading 0.5 rad.
    assert!((scan.laser_pose_in_robot.x - 0.25).abs() < 1e-4 && scan.laser_pose_in_robot.y.abs() < 1e-4);
}

fn other_msg<T>(r: Result<T, mcl_logs::LogError>) -> String {
    match r {
        Ok(_) => "parsed".to_owned(),
        Err(e) => e.to_string(),
    }
}

#[test]
fn trajectory_relations_and_join_cases() {
    let traj = |s: &str| other_msg(parse_trajectory(s.as_bytes(), "traj.txt"));
    assert_eq!(traj("# t x y th\n1 2 3 0.5\n2 2 3 0.5 100 50.5\n"), "parsed");
    assert_eq!(traj("1 2 3 0.5 100\n"), "traj.txt:1: the line has 5 columns, expected 4, 6 or 12");
    assert_eq!(traj("1 2 nan 0.5\n"), "traj.txt:1: field 'y': value NaN is not finite");
    assert_eq!(traj("1 2 3 0.5 1.5 50\n"), "traj.txt:1: field 'n_particles': `1.5` is not a non-negative integer");
    let tum = |s: &str| other_msg(parse_tum(s.as_bytes(), "t.tum"));
    assert_eq!(tum("1 2 3 0 0 0 0 1\n"), "parsed");
    // Quaternion components near the largest f64 do not overflow: (0, 0, 1, 1) turns by 90°.
    let huge = parse_tum("1 2 3 0 0 0 1e308 1e308\n".as_bytes(), "t.tum").unwrap();
    assert!((huge.points[0].pose.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(tum("1 2 3 0 0 0 0 0\n"), "t.tum:1: field 'qw': the quaternion is zero");
    assert_eq!(tum("1 2 3 0 0 0 0\n"), "t.tum:1: the line has 7 columns, expected 8");
    let rel = |s: &str| other_msg(parse_relations(s.as_bytes(), "r.rel"));
    assert_eq!(rel("1 2 0.1 0 0 0 0 0.2\n"), "parsed");
    assert_eq!(rel("1 2 0.1 0 0 0 0.2\n"), "r.rel:1: the line has 7 columns, expected 8");
    assert_eq!(rel("1 2 0.1 0 0 0 0 yaw\n"), "r.rel:1: field 'yaw': `yaw` is not a number");
    let join = |s: &str| other_msg(parse_join_table(s.as_bytes(), "j.txt"));
    assert_eq!(join("1 2 3 4 5 6 7\n2 2 3 4 5 6 7\n"), "parsed");
    assert_eq!(
        join("# h\n1 2 3 4 5 6 7 8\n2 3 4 5 6 7 8\n"),
        "j.txt:3: the line has 7 columns, expected 8, as the first line"
    );
    assert_eq!(join("1 2 3 4 5 6\n"), "j.txt:1: the line has 6 columns, expected 7 or 8");
    assert_eq!(join("1.5 2 3 4 5 6 7 8\n"), "j.txt:1: field 'raw_flaser_index': `1.5` is not a non-negative integer");
    let align = |s: &str| other_msg(parse_map_alignments(s.as_bytes(), "a.txt"));
    assert_eq!(align("m.pgm 10x10 1 2 3\n"), "parsed");
    assert_eq!(align("m.pgm 10x10 one 2 3\n"), "a.txt:1: field 'phi_deg': `one` is not a number");
}

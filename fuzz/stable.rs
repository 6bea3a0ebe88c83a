//! The seeded mutator and case runner of the stable fuzz tests (`crates/*/tests/fuzz_stable.rs`), which fuzz every
//! parser of the cargo-fuzz targets of this folder inside `cargo test` on the stable toolchain. Each test file
//! includes this file with `#[path = "../../../fuzz/stable.rs"] mod stable;`; it needs nothing but `std`.
//!
//! A case is a seed (a valid fixture or a broken file of `fixtures/bad/`) changed by one to four stacked mutations
//! that keep most of its structure: bit flips, byte changes, insertions, deletions and truncations of bytes and of
//! whole lines, duplicated and swapped lines, lines and tokens spliced in from other seeds, swapped, deleted and
//! duplicated tokens, and numbers replaced by hostile ones (`0`, `-0`, `1e308`, `NaN`, `inf`, 2³², 2⁶⁴, hundreds
//! of digits …). Formats with binary headers and checksums add their own mutations on top (see the test files).
//!
//! [`run`] feeds each case to a check under `catch_unwind`; a panic (of the parser or of a failed invariant) saves
//! the input under the system's temporary folder and the test fails naming the file, the seed and the case. The
//! streams are fixed: case `k` of a parser is the same on every machine. Environment variables:
//! `MCL_FUZZ_CASES=N` runs N cases per parser instead of the default, `MCL_FUZZ_SEED=S` picks another stream,
//! `MCL_FUZZ_REPLAY=FILE` (an absolute path, as a failure prints it) runs the checks on that one file only.

#![allow(dead_code)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A SplitMix64 stream: small, fast and the same everywhere.
pub struct Rng(u64);

impl Rng {
    /// The stream of `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A whole number in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next_u64() % n as u64) as usize }
    }

    /// True with probability `1 / n`.
    pub fn one_in(&mut self, n: usize) -> bool {
        self.below(n) == 0
    }

    /// One element of a non-empty slice.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Numbers that parsers get wrong: signed zero, the ends of `f64`, non-finite spellings, integers just past 32 and
/// 64 bits, and malformed ones.
pub const HOSTILE_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "1e400",
    "NaN",
    "nan",
    "-nan",
    ".nan",
    "inf",
    "-inf",
    "+inf",
    "infinity",
    ".inf",
    "-.inf",
    "4294967295",
    "4294967296",
    "-2147483649",
    "9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "-18446744073709551616",
    "0x10",
    "1e",
    "--1",
    "1.2.3",
    "",
];

/// A hostile number: one of [`HOSTILE_NUMBERS`] or a very long digit string (an integer, a fraction or an
/// exponent of hundreds of digits).
pub fn hostile_number(rng: &mut Rng) -> Vec<u8> {
    match rng.below(8) {
        0 => {
            let mut s = b"1".to_vec();
            s.extend(std::iter::repeat_n(b'0', 300 + rng.below(200)));
            s
        }
        1 => {
            let mut s = b"0.".to_vec();
            s.extend(std::iter::repeat_n(b'0', 300 + rng.below(200)));
            s.push(b'1');
            s
        }
        2 => {
            let mut s = b"1e".to_vec();
            s.extend(std::iter::repeat_n(b'9', 20 + rng.below(200)));
            s
        }
        _ => rng.pick(HOSTILE_NUMBERS).as_bytes().to_vec(),
    }
}

/// Bytes that change the meaning of text formats (separators, signs, YAML and comment syntax) or are no text.
const INTERESTING_BYTES: &[u8] = b"\n\r\t -+.,:[]{}#'\"e0129\x00\x7f\x80\xff";

fn random_byte(rng: &mut Rng) -> u8 {
    if rng.one_in(2) { *rng.pick(INTERESTING_BYTES) } else { rng.next_u64() as u8 }
}

/// The byte ranges of the lines of `data`, each with its line end.
pub fn lines(data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in data.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < data.len() {
        out.push((start, data.len()));
    }
    out
}

/// The byte ranges of the tokens of `data`: maximal runs of bytes that are not ASCII white space.
pub fn tokens(data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &b) in data.iter().enumerate() {
        match (b.is_ascii_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, data.len()));
    }
    out
}

/// The byte ranges of the numbers of `data`: maximal runs of digits, signs, points and exponents holding a digit
/// (so `[0.0,` gives `0.0` and the brackets stay).
pub fn numbers(data: &[u8]) -> Vec<(usize, usize)> {
    let numeric = |b: u8| b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.' | b'e' | b'E');
    let mut out = Vec::new();
    let mut i = 0;
    while i < data.len() {
        if numeric(data[i]) {
            let s = i;
            while i < data.len() && numeric(data[i]) {
                i += 1;
            }
            if data[s..i].iter().any(u8::is_ascii_digit) {
                out.push((s, i));
            }
        } else {
            i += 1;
        }
    }
    out
}

fn replace(data: &mut Vec<u8>, (start, end): (usize, usize), with: &[u8]) {
    data.splice(start..end, with.iter().copied());
}

/// A line of another seed (or of this one), for splicing.
fn donor_piece(rng: &mut Rng, donors: &[Vec<u8>], piece: fn(&[u8]) -> Vec<(usize, usize)>) -> Vec<u8> {
    let donor = rng.pick(donors);
    let pieces = piece(donor);
    if pieces.is_empty() {
        return Vec::new();
    }
    let (s, e) = *rng.pick(&pieces);
    donor[s..e].to_vec()
}

/// Changes `data` in place by one mutation chosen at random; `donors` (non-empty) give lines and tokens to splice.
pub fn mutate_once(rng: &mut Rng, data: &mut Vec<u8>, donors: &[Vec<u8>]) {
    let len = data.len();
    match rng.below(20) {
        // Bytes.
        0 if len > 0 => {
            let i = rng.below(len);
            data[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            data[i] = random_byte(rng);
        }
        2 => {
            let at = rng.below(len + 1);
            let n = 1 + rng.below(8);
            let bytes: Vec<u8> = (0..n).map(|_| random_byte(rng)).collect();
            data.splice(at..at, bytes);
        }
        3 if len > 0 => {
            let at = rng.below(len);
            let n = (1 + rng.below(16)).min(len - at);
            data.drain(at..at + n);
        }
        4 => data.truncate(rng.below(len + 1)),
        5 if len > 0 => {
            let at = rng.below(len);
            let n = (1 + rng.below(64)).min(len - at);
            let copy = data[at..at + n].to_vec();
            let to = rng.below(len + 1);
            data.splice(to..to, copy);
        }
        // Lines.
        6 | 7 => {
            let ls = lines(data);
            if !ls.is_empty() {
                let (s, e) = *rng.pick(&ls);
                data.drain(s..e);
            }
        }
        8 => {
            let ls = lines(data);
            if !ls.is_empty() {
                let (s, e) = *rng.pick(&ls);
                let mut copy = data[s..e].to_vec();
                if copy.last() != Some(&b'\n') {
                    copy.insert(0, b'\n');
                }
                let times = if rng.one_in(8) { 2 + rng.below(30) } else { 1 };
                for _ in 0..times {
                    data.splice(e..e, copy.iter().copied());
                }
            }
        }
        9 => {
            let ls = lines(data);
            if ls.len() >= 2 {
                let (a, b) = (rng.below(ls.len()), rng.below(ls.len()));
                let (a, b) = (ls[a.min(b)], ls[a.max(b)]);
                if a != b {
                    let (first, second) = (data[a.0..a.1].to_vec(), data[b.0..b.1].to_vec());
                    replace(data, b, &first);
                    replace(data, a, &second);
                }
            }
        }
        10 => {
            let mut line = donor_piece(rng, donors, lines);
            if line.last() != Some(&b'\n') {
                line.push(b'\n');
            }
            let starts: Vec<usize> = lines(data).iter().map(|l| l.0).chain([len]).collect();
            let at = *rng.pick(&starts);
            data.splice(at..at, line);
        }
        11 => {
            let ls = lines(data);
            if !ls.is_empty() {
                let (s, e) = *rng.pick(&ls);
                let cut = s + rng.below(e - s);
                data.drain(cut..e.saturating_sub(1).max(cut));
            }
        }
        // Tokens and numbers.
        12..=14 => {
            let ns = numbers(data);
            if !ns.is_empty() {
                let at = *rng.pick(&ns);
                let with = hostile_number(rng);
                replace(data, at, &with);
            }
        }
        15 => {
            let ts = tokens(data);
            if ts.len() >= 2 {
                let (a, b) = (rng.below(ts.len()), rng.below(ts.len()));
                let (a, b) = (ts[a.min(b)], ts[a.max(b)]);
                if a != b {
                    let (first, second) = (data[a.0..a.1].to_vec(), data[b.0..b.1].to_vec());
                    replace(data, b, &first);
                    replace(data, a, &second);
                }
            }
        }
        16 => {
            let ts = tokens(data);
            if !ts.is_empty() {
                let at = *rng.pick(&ts);
                let with = donor_piece(rng, donors, tokens);
                replace(data, at, &with);
            }
        }
        17 => {
            let ts = tokens(data);
            if !ts.is_empty() {
                let (s, e) = *rng.pick(&ts);
                if rng.one_in(2) {
                    data.drain(s..e);
                } else {
                    let mut copy = data[s..e].to_vec();
                    copy.push(b' ');
                    data.splice(s..s, copy);
                }
            }
        }
        // The head of this input and the tail of another.
        18 => {
            let donor = rng.pick(donors);
            let cut = rng.below(len + 1);
            let from = rng.below(donor.len() + 1);
            data.truncate(cut);
            data.extend_from_slice(&donor[from..]);
        }
        // A number somewhere in the input becomes a slightly different valid one.
        _ => {
            let ns = numbers(data);
            if !ns.is_empty() {
                let at = *rng.pick(&ns);
                let with = match rng.below(4) {
                    0 => b"1".to_vec(),
                    1 => b"2".to_vec(),
                    2 => format!("{}", rng.below(1000)).into_bytes(),
                    _ => format!("-{}.5", rng.below(100)).into_bytes(),
                };
                replace(data, at, &with);
            }
        }
    }
}

/// One to four stacked [`mutate_once`] mutations of `seed`.
pub fn mutate(rng: &mut Rng, seed: &[u8], donors: &[Vec<u8>]) -> Vec<u8> {
    let mut data = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        mutate_once(rng, &mut data, donors);
    }
    data
}

/// What a check says about an input: accepted by the parser (and the invariants held) or refused with an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The parser returned a value.
    Accepted,
    /// The parser returned an error.
    Refused,
}

/// The number of cases per parser: `MCL_FUZZ_CASES`, else `default`.
pub fn cases(default: usize) -> usize {
    match std::env::var("MCL_FUZZ_CASES") {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("MCL_FUZZ_CASES={v}: expected a whole number")),
        Err(_) => default,
    }
}

/// The stream: `MCL_FUZZ_SEED`, else a fixed value.
pub fn base_seed() -> u64 {
    match std::env::var("MCL_FUZZ_SEED") {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("MCL_FUZZ_SEED={v}: expected a whole number")),
        Err(_) => 20_261_221,
    }
}

/// The FNV-1a hash of a name, so that each parser has its own stream.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// The message of a panic payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(a panic without a message)".into())
}

/// A case longer than this is reported like a panic: a parser must refuse a hostile input quickly.
const SLOW_CASE: Duration = Duration::from_secs(10);

/// What [`run`] did: the cases, how many inputs were accepted, the time taken and the slowest case.
#[derive(Debug)]
pub struct Report {
    /// Cases run (the seeds first, unchanged, then mutations).
    pub cases: usize,
    /// Cases the parser accepted (the invariants held on each).
    pub accepted: usize,
    /// Wall time of all cases.
    pub elapsed: Duration,
    /// The longest case.
    pub slowest: Duration,
}

/// Runs `check` on every seed and on `cases(default_cases)` mutations of them made by `mutator` (half of them of a
/// seed the parser accepts), each under
/// `catch_unwind`; fails (after at most five failing cases) naming, for each panic or slow case, the file under the
/// temporary folder that holds its input; fails too when fewer than 2 % of the cases are accepted (mutations that
/// all stop at the first check test little). With `MCL_FUZZ_REPLAY=FILE`, runs `check` on that file only.
pub fn run(
    name: &str,
    seeds: &[Vec<u8>],
    default_cases: usize,
    mutator: impl Fn(&mut Rng, &[u8], &[Vec<u8>]) -> Vec<u8>,
    check: impl Fn(&[u8]) -> Verdict,
) -> Report {
    assert!(!seeds.is_empty(), "{name}: no seeds");
    if let Some(file) = std::env::var_os("MCL_FUZZ_REPLAY") {
        let data = std::fs::read(&file).unwrap_or_else(|e| panic!("MCL_FUZZ_REPLAY={}: {e}", file.display()));
        let verdict = check(&data);
        eprintln!("{name}: {} -> {verdict:?}", PathBuf::from(file).display());
        return Report {
            cases: 1,
            accepted: (verdict == Verdict::Accepted) as usize,
            elapsed: Duration::ZERO,
            slowest: Duration::ZERO,
        };
    }
    let seed = base_seed();
    let total = seeds.len() + cases(default_cases);
    let mut failures = Vec::new();
    let (mut accepted, mut slowest) = (0, Duration::ZERO);
    let mut valid = Vec::new();
    let start = Instant::now();
    for case in 0..total {
        let input = if case < seeds.len() {
            seeds[case].clone()
        } else {
            let mut rng = Rng::new(seed ^ name_hash(name) ^ (case as u64).wrapping_mul(0xd134_2543_de82_ef95));
            // Half of the cases start from a seed the parser accepts, so that mutations reach past the first check.
            let parent = match valid.is_empty() || rng.one_in(2) {
                true => rng.below(seeds.len()),
                false => *rng.pick(&valid),
            };
            mutator(&mut rng, &seeds[parent], seeds)
        };
        let t = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| check(&input)));
        let took = t.elapsed();
        slowest = slowest.max(took);
        let fault = match outcome {
            Ok(Verdict::Accepted) => {
                accepted += 1;
                if case < seeds.len() {
                    valid.push(case);
                }
                None
            }
            Ok(Verdict::Refused) => None,
            Err(payload) => Some(format!("panicked: {}", panic_message(payload.as_ref()))),
        };
        let fault = fault.or_else(|| (took > SLOW_CASE).then(|| format!("took {:.1} s", took.as_secs_f64())));
        if let Some(fault) = fault {
            let path = std::env::temp_dir().join(format!("mcl-fuzz-{name}-seed{seed}-case{case}.bin"));
            let saved = match std::fs::write(&path, &input) {
                Ok(()) => format!("input saved to {}", path.display()),
                Err(e) => format!("input not saved ({e}): {:?}", String::from_utf8_lossy(&input)),
            };
            eprintln!("{name}: case {case} (MCL_FUZZ_SEED={seed}) {fault}; {saved}");
            failures.push(format!("case {case}: {fault}; {saved}"));
            if failures.len() >= 5 {
                break;
            }
        }
    }
    let report = Report { cases: total, accepted, elapsed: start.elapsed(), slowest };
    eprintln!(
        "{name}: {} cases ({} accepted) in {:.2} s, slowest {:.1} ms (MCL_FUZZ_SEED={seed})",
        report.cases,
        report.accepted,
        report.elapsed.as_secs_f64(),
        report.slowest.as_secs_f64() * 1e3
    );
    assert!(
        failures.is_empty(),
        "{name}: {} failing case(s) of stream MCL_FUZZ_SEED={seed} (rerun one with MCL_FUZZ_REPLAY=FILE):\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        report.accepted * 50 > report.cases,
        "{name}: fewer than 2 % of the cases were accepted, so few reach past the parser's first checks: {report:?}"
    );
    report
}

/// A fixture of the repository, read whole (`relative` to the workspace root).
pub fn fixture(relative: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(relative);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every file of `fixtures/bad/` whose name starts with `prefix` and ends with `suffix`, read whole.
pub fn bad_files(prefix: &str, suffix: &str) -> Vec<Vec<u8>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bad");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix) && n.ends_with(suffix))
        .collect();
    names.sort();
    assert!(!names.is_empty(), "no fixtures/bad/{prefix}*{suffix}");
    names.iter().map(|n| std::fs::read(dir.join(n)).expect("a file of fixtures/bad")).collect()
}

/// The first `head` lines of `text` and the first `per_keyword` lines starting with each of `keywords`, in file
/// order: a small seed that holds every kind of message of a long log.
pub fn excerpt(text: &[u8], head: usize, keywords: &[&str], per_keyword: usize) -> Vec<u8> {
    let mut taken = vec![0; keywords.len()];
    let mut out = Vec::new();
    for (i, (s, e)) in lines(text).into_iter().enumerate() {
        let line = &text[s..e];
        let keep = i < head
            || keywords.iter().enumerate().any(|(k, w)| {
                let hit = line.starts_with(w.as_bytes()) && line.get(w.len()) == Some(&b' ') && taken[k] < per_keyword;
                if hit {
                    taken[k] += 1;
                }
                hit
            });
        if keep {
            out.extend_from_slice(line);
        }
    }
    out
}

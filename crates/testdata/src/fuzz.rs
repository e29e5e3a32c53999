//! Mutations of real input files for the parsers' fuzz tests: proptest
//! drives them (`cargo fuzz` needs a nightly compiler this workspace does
//! not use), shrinks a failing case to a small edit, and keeps it in the
//! test's `proptest-regressions/` file, which reruns it first from then on.
//!
//! A test runs `PROPTEST_CASES` cases (default [`DEFAULT_CASES`], seconds
//! in CI); the longer run is `PROPTEST_CASES=20000 cargo test --release
//! --test fuzz`.

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::Config;

/// Cases per fuzz test when `PROPTEST_CASES` is unset.
pub const DEFAULT_CASES: u32 = 64;

/// The config of a fuzz test: `PROPTEST_CASES` or [`DEFAULT_CASES`].
pub fn config() -> Config {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(DEFAULT_CASES);
    Config { cases, ..Config::default() }
}

/// Tokens that parsers of numbers, JSON and headers trip on.
const TOKENS: &[&str] = &[
    "nan", "NaN", "inf", "-inf", "1e309", "-1", "0", "-0", "4294967296", "18446744073709551616", "0.5", ",", " ", "\n", "\r\n",
    "\"", "{", "}", "[", "]", ":", "null", "true", "\u{0}", "\u{feff}", "é", "end_header\n", "element vertex 4294967295\n",
    "property float x\n", "format binary_big_endian 1.0\n",
];

/// One edit of a file's bytes; positions are taken modulo the current length.
#[derive(Clone, Debug)]
pub enum Edit {
    /// Overwrite one byte.
    Byte(Index, u8),
    /// Insert a token.
    Insert(Index, usize),
    /// Remove a run of bytes.
    Remove(Index, u8),
    /// Copy a run of the file elsewhere (repeats a line, a field, a chunk).
    Duplicate(Index, Index, u8),
    /// Cut the file here.
    Truncate(Index),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<Index>(), any::<u8>()).prop_map(|(at, byte)| Edit::Byte(at, byte)),
        (any::<Index>(), 0..TOKENS.len()).prop_map(|(at, token)| Edit::Insert(at, token)),
        (any::<Index>(), 1..64u8).prop_map(|(at, len)| Edit::Remove(at, len)),
        (any::<Index>(), any::<Index>(), 1..64u8).prop_map(|(from, to, len)| Edit::Duplicate(from, to, len)),
        any::<Index>().prop_map(Edit::Truncate),
    ]
}

/// One to six edits.
pub fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(), 1..=6)
}

/// `seed` with `edits` applied in order.
pub fn mutate(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    for edit in edits {
        let len = bytes.len();
        let at = |i: &Index| if len == 0 { 0 } else { i.index(len + 1) };
        match edit {
            Edit::Byte(i, byte) if len > 0 => {
                let k = i.index(len);
                bytes[k] = *byte;
            }
            Edit::Byte(..) => {}
            Edit::Insert(i, token) => {
                let k = at(i);
                bytes.splice(k..k, TOKENS[*token].bytes());
            }
            Edit::Remove(i, n) => {
                let k = at(i).min(len);
                bytes.drain(k..(k + usize::from(*n)).min(len));
            }
            Edit::Duplicate(from, to, n) if len > 0 => {
                let k = from.index(len);
                let chunk: Vec<u8> = bytes[k..(k + usize::from(*n)).min(len)].to_vec();
                let target = to.index(len + 1);
                bytes.splice(target..target, chunk);
            }
            Edit::Duplicate(..) => {}
            Edit::Truncate(i) => bytes.truncate(at(i)),
        }
    }
    bytes
}

//! Writing results: CSV rows that round-trip, files that appear whole,
//! progress bars that only show on a terminal.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use flexcrank::State;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::BadInput;

pub use flexcrank::files::{partial_path, write_atomic};

/// Appends `v` as the shortest text that parses back to the same bits:
/// plain decimals for moderate magnitudes, exponent form for small or
/// large ones (elastic DOFs are ~1e-6 m), laid out as std's `{}` and
/// `{:e}` lay them out. The digits come from Żmij (the `zmij` crate,
/// Schubfach's shortest digits), about six times as fast as std's `{:e}`
/// and twice as fast as Ryū (10⁶ numbers near 10⁻⁶), laid out without a second pass where its text already is std's
/// (nearly every number of a row). The text is std's but where two
/// shortest digit strings are equally near (an exact tie, possible only
/// for numbers with short binary fractions): Żmij then takes the even
/// one, std the one rounded up. Both parse back to the same bits.
pub fn push_number(out: &mut Vec<u8>, v: f64) {
    if v == 0.0 || !v.is_finite() {
        // std's own text of these: "0", "-0", "NaN", "inf", "-inf".
        let text: &[u8] = if v.is_nan() {
            b"NaN"
        } else if v.is_infinite() {
            if v > 0.0 {
                b"inf"
            } else {
                b"-inf"
            }
        } else if v.is_sign_negative() {
            b"-0"
        } else {
            b"0"
        };
        out.extend_from_slice(text);
        return;
    }
    let mut digits = zmij::Buffer::new();
    let bytes = digits.format_finite(v).as_bytes();
    // Żmij takes the exponent form ("d.ddde-7", "de-7", "d.ddde+16") below
    // 1e-5 and from 1e16 only, where `{:e}` is wanted too, and lays it out
    // as `{:e}` does but for the sign of a positive exponent, which `{:e}`
    // leaves out. Most of a row (the elastic DOFs) is this. The exponent
    // is the text's last 5 bytes at most ("e-324").
    let tail = bytes.len().saturating_sub(5);
    if let Some(at) = bytes[tail..]
        .iter()
        .position(|&b| b == b'e')
        .map(|i| tail + i)
    {
        if bytes.get(at + 1) == Some(&b'+') {
            out.extend_from_slice(&bytes[..=at]);
            out.extend_from_slice(&bytes[at + 2..]);
        } else {
            out.extend_from_slice(bytes);
        }
        return;
    }
    // In `{}`'s range Żmij writes the plain form, as `{}` does, but for the
    // ".0" it gives a whole number: most of a row's other numbers.
    if (1e-3..1e7).contains(&v.abs()) {
        out.extend_from_slice(bytes.strip_suffix(b".0").unwrap_or(bytes));
        return;
    }
    // Żmij's plain form outside `{}`'s range ([1e-5, 1e-3) and [1e7,
    // 1e16)): `{:e}`'s d.ddde-4, de7. Below 1e-3 ("0.000ddd", with no
    // trailing zeros) the digits are those after the zeros, and the zeros
    // count the exponent: many of a row's rotations and deflections.
    let unsigned = bytes.strip_prefix(b"-").unwrap_or(bytes);
    if let Some(fraction) = unsigned.strip_prefix(b"0.") {
        let zeros = fraction.iter().take_while(|&&b| b == b'0').count();
        if let Some((&first, rest)) = fraction[zeros..].split_first() {
            if v < 0.0 {
                out.push(b'-');
            }
            push_scientific(out, first, rest, -(zeros as i32) - 1);
            return;
        }
    }
    let (digits, point) = shortest_digits(bytes);
    if v < 0.0 {
        out.push(b'-');
    }
    push_scientific(out, digits[0], &digits[1..], point - 1);
}

/// `{:e}`'s text of the digits `first`, `rest` (no trailing zeros) at
/// exponent `e`, unsigned: d.ddde-4, de7.
fn push_scientific(out: &mut Vec<u8>, first: u8, rest: &[u8], e: i32) {
    out.push(first);
    if !rest.is_empty() {
        out.push(b'.');
        out.extend_from_slice(rest);
    }
    out.push(b'e');
    if e < 0 {
        out.push(b'-');
    }
    let e = e.unsigned_abs();
    let mut started = false;
    for div in [100, 10, 1] {
        let d = (e / div % 10) as u8;
        if started || d != 0 || div == 1 {
            out.push(b'0' + d);
            started = true;
        }
    }
}

/// The significant digits of Żmij's plain text of a finite nonzero number
/// (no exponent; no leading or trailing zeros, at most 17) and the
/// position of the decimal point: the number is ±0.d₁d₂… × 10^point. One
/// pass over the bytes.
fn shortest_digits(text: &[u8]) -> (Digits, i32) {
    let mut digits = Digits::default();
    let (mut point, mut integral) = (0, true);
    for &b in text {
        match b {
            b'-' => {}
            b'.' => integral = false,
            // A leading zero: one place further right, if after the point.
            b'0' if digits.len == 0 => point -= i32::from(!integral),
            _ => {
                digits.push(b);
                point += i32::from(integral);
            }
        }
    }
    while digits.len > 0 && digits.buf[digits.len - 1] == b'0' {
        digits.len -= 1;
    }
    (digits, point)
}

/// Up to 24 ASCII digits (Żmij's text of a double holds at most 17
/// significant ones).
#[derive(Default)]
struct Digits {
    buf: [u8; 24],
    len: usize,
}

impl Digits {
    fn push(&mut self, b: u8) {
        self.buf[self.len] = b;
        self.len += 1;
    }
}

impl std::ops::Deref for Digits {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// The columns every CSV of states starts with; the elastic DOFs follow.
pub const STATE_COLUMNS: [&str; 9] = [
    "t", "phi", "omega", "alpha", "psi", "slider_x", "slider_v", "torque", "mid_defl",
];

/// A CSV file written to `<name>.partial` and renamed on success, so a
/// reader never sees a torn file.
pub struct CsvOut {
    w: BufWriter<File>,
    /// A row's text, kept from row to row.
    line: Vec<u8>,
    /// The columns written, as indices into [`STATE_COLUMNS`] then the
    /// elastic DOFs.
    pick: Vec<usize>,
    tmp: PathBuf,
    dest: PathBuf,
}

/// The indices of `names` among [`STATE_COLUMNS`] then `dof_names`, in the
/// order given, or what is wrong with them: an unknown name (the error
/// lists the known ones), one named twice, or none.
pub fn pick_columns(names: &[String], dof_names: &[String]) -> Result<Vec<usize>, BadInput> {
    let known: Vec<&str> = STATE_COLUMNS
        .iter()
        .copied()
        .chain(dof_names.iter().map(String::as_str))
        .collect();
    let mut pick = Vec::with_capacity(names.len());
    for name in names {
        let Some(i) = known.iter().position(|k| k == name) else {
            return Err(BadInput(format!(
                "--columns: no column {name:?} for this config; its columns are {}",
                known.join(", ")
            )));
        };
        if pick.contains(&i) {
            return Err(BadInput(format!("--columns: {name:?} is named twice")));
        }
        pick.push(i);
    }
    if pick.is_empty() {
        return Err(BadInput("--columns: no column named".into()));
    }
    Ok(pick)
}

impl CsvOut {
    /// Creates `<dest>.partial` and writes the header: the simulate columns,
    /// then the elastic DOF names; or the columns `pick` names
    /// ([`pick_columns`] of the same `dof_names`), in its order.
    pub fn create(
        dest: &Path,
        dof_names: &[String],
        pick: Option<Vec<usize>>,
    ) -> anyhow::Result<Self> {
        let tmp = partial_path(dest);
        let f = File::create(&tmp)
            .with_context(|| format!("cannot create output {}", tmp.display()))?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        let pick = pick.unwrap_or_else(|| (0..STATE_COLUMNS.len() + dof_names.len()).collect());
        for (k, &i) in pick.iter().enumerate() {
            let sep = if k > 0 { "," } else { "" };
            let name = match STATE_COLUMNS.get(i) {
                Some(n) => n,
                None => dof_names[i - STATE_COLUMNS.len()].as_str(),
            };
            write!(w, "{sep}{name}")?;
        }
        writeln!(w)?;
        Ok(CsvOut {
            w,
            line: Vec::new(),
            pick,
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// Appends one state: the row formed whole, then written at once.
    pub fn row(&mut self, s: &State) -> anyhow::Result<()> {
        let head = [
            s.time, s.phi, s.omega, s.alpha, s.psi, s.slider_x, s.slider_v, s.torque, s.mid_defl,
        ];
        let line = &mut self.line;
        line.clear();
        for (k, &i) in self.pick.iter().enumerate() {
            if k > 0 {
                line.push(b',');
            }
            // The state's DOFs are the header's: one simulator's.
            let v = match head.get(i) {
                Some(&v) => v,
                None => s.elastic[i - head.len()],
            };
            push_number(line, v);
        }
        line.push(b'\n');
        self.w
            .write_all(line)
            .with_context(|| format!("cannot write {}", self.tmp.display()))
    }

    /// Flushes, syncs and renames into place.
    pub fn finish(self) -> anyhow::Result<()> {
        let file = self
            .w
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("cannot write {}", self.tmp.display()))?;
        file.sync_all()
            .with_context(|| format!("cannot flush {}", self.tmp.display()))?;
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!(
                "cannot rename {} to {}",
                self.tmp.display(),
                self.dest.display()
            )
        })
    }
}

/// A progress bar on stderr, drawn only on a terminal and only once the run
/// has taken more than a second.
pub struct Progress {
    bar: ProgressBar,
    group: Option<MultiProgress>,
    start: Instant,
    shown: Arc<AtomicBool>,
    tty: bool,
}

/// Several bars drawn together (parallel runs).
pub struct ProgressGroup {
    multi: MultiProgress,
    start: Instant,
    shown: Arc<AtomicBool>,
}

fn style() -> ProgressStyle {
    ProgressStyle::with_template("{prefix:>18} {bar:40} {percent:>3}% {elapsed_precise} eta {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
}

impl ProgressGroup {
    /// An empty, hidden group.
    pub fn new() -> Self {
        ProgressGroup {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::hidden()),
            start: Instant::now(),
            shown: Arc::new(AtomicBool::new(false)),
        }
    }

    /// A bar of `total` units in the group, labelled.
    pub fn bar(&self, total: u64, label: &str) -> Progress {
        let bar = self.multi.add(ProgressBar::new(total));
        bar.set_style(style());
        bar.set_prefix(label.to_string());
        Progress {
            bar,
            group: Some(self.multi.clone()),
            start: self.start,
            shown: Arc::clone(&self.shown),
            tty: std::io::stderr().is_terminal(),
        }
    }
}

impl Progress {
    /// A lone bar for `total` units.
    pub fn new(total: u64) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        bar.set_style(style());
        Progress {
            bar,
            group: None,
            start: Instant::now(),
            shown: Arc::new(AtomicBool::new(false)),
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Moves the bar, once shown: until then it is left where it is, since
    /// indicatif reads the clock at every move (a whole run's rows' worth
    /// of reads where stderr is not a terminal), and the first move after
    /// showing it sets the position all the same.
    pub fn set(&self, pos: u64) {
        if self.tty
            && !self.shown.load(Ordering::Relaxed)
            && self.start.elapsed() > Duration::from_secs(1)
            && !self.shown.swap(true, Ordering::SeqCst)
        {
            match &self.group {
                Some(m) => m.set_draw_target(ProgressDrawTarget::stderr()),
                None => self.bar.set_draw_target(ProgressDrawTarget::stderr()),
            }
        }
        if self.shown.load(Ordering::Relaxed) {
            self.bar.set_position(pos);
        }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        if self.shown.load(Ordering::SeqCst) {
            self.bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every number reads back as the same bits, with as few significant
    /// digits as std's text and in the same form; the text is std's but
    /// for exact ties between two shortest digit strings. Over 10⁶ random
    /// bit patterns (every magnitude), 2·10⁵ numbers in the plain range,
    /// numbers with short binary fractions (the ties' home), powers of ten
    /// and the forms' boundaries.
    #[test]
    fn numbers_read_back_and_are_written_as_std_writes_them() {
        let std_text = |v: f64| {
            if v == 0.0 || (1e-3..1e7).contains(&v.abs()) {
                format!("{v}")
            } else {
                format!("{v:e}")
            }
        };
        let significant = |t: &str| {
            let m = t.split('e').next().unwrap_or(t);
            let d: String = m.chars().filter(char::is_ascii_digit).collect();
            d.trim_start_matches('0').trim_end_matches('0').len()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut values: Vec<f64> = (0..1_000_000)
            .map(|_| f64::from_bits(rng.random::<u64>()))
            .collect();
        values.extend((0..200_000).map(|_| rng.random_range(-10.0..23.3f64).exp2() * 1e-3));
        values.extend((0..200_000).map(|_| {
            let bits = rng.random_range(1..40);
            rng.random_range(1..1u64 << 40) as f64 / (1u64 << bits) as f64
        }));
        for e in -320..309 {
            let p = format!("1e{e}").parse::<f64>().unwrap();
            values.extend([p, -p, 1.5 * p, 0.999_999_999_999_999_9 * p]);
        }
        values.extend([
            1e-3,
            1e7,
            9_999_999.999_999_998,
            0.000_999_999_999_999_999_9,
            1234567.0,
            100.0,
            0.5,
            -0.0,
            0.0,
            f64::MIN_POSITIVE,
            5e-324,
            -f64::MAX,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ]);
        let mut buf = Vec::new();
        for v in values {
            buf.clear();
            push_number(&mut buf, v);
            let got = std::str::from_utf8(&buf).unwrap();
            let want = std_text(v);
            if got == want {
                continue;
            }
            let back: f64 = got.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{got} for {want}");
            assert_eq!(significant(got), significant(&want), "{got} for {want}");
            assert_eq!(got.contains('e'), want.contains('e'), "{got} for {want}");
            assert_eq!(got.len(), want.len(), "{got} for {want}");
        }
    }
}

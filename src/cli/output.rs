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

pub use flexcrank::files::{partial_path, write_atomic};

/// Writes `v` as the shortest text that parses back to the same bits:
/// plain decimals for moderate magnitudes, exponent form for small or
/// large ones (elastic DOFs are ~1e-6 m), laid out as std's `{}` and
/// `{:e}` lay them out. The digits come from Ryū (the `ryu` crate), about
/// twice as fast as std's, laid out without a second pass where its text
/// already is std's (nearly every number of a row). The
/// text is std's but where two shortest digit strings are equally near
/// (an exact tie, possible only for numbers with short binary fractions):
/// Ryū then takes the even one, std the one rounded up. Both parse back to
/// the same bits.
pub fn write_number(w: &mut impl Write, v: f64) -> std::io::Result<()> {
    if v == 0.0 || !v.is_finite() {
        return write!(w, "{v}");
    }
    let mut ryu = ryu::Buffer::new();
    let text = ryu.format_finite(v);
    // Ryū takes the exponent form ("d.ddde-7", "de-7", "d.ddde16") below
    // 1e-5 and from 1e16 only, where `{:e}` is wanted too, and lays it out
    // as `{:e}` does: as it is. Most of a row (the elastic DOFs) is this.
    let bytes = text.as_bytes();
    if bytes.contains(&b'e') {
        return w.write_all(bytes);
    }
    // In `{}`'s range Ryū writes the plain form, as `{}` does, but for the
    // ".0" it gives a whole number: most of a row's other numbers.
    if (1e-3..1e7).contains(&v.abs()) {
        return w.write_all(bytes.strip_suffix(b".0").unwrap_or(bytes));
    }
    // Ryū's plain form outside `{}`'s range ([1e-5, 1e-3) and [1e7,
    // 1e16)): `{:e}`'s d.ddde-4, de7, from the digits.
    let (digits, point) = shortest_digits(text);
    // The longest text: a sign, 17 digits, a point and "e-5" (22 bytes).
    let mut out = [0u8; 32];
    let mut n = 0;
    let mut put = |b: u8| {
        out[n] = b;
        n += 1;
    };
    if v < 0.0 {
        put(b'-');
    }
    put(digits[0]);
    if digits.len() > 1 {
        put(b'.');
        digits[1..].iter().for_each(|&d| put(d));
    }
    put(b'e');
    let e = point - 1;
    if e < 0 {
        put(b'-');
    }
    let e = e.unsigned_abs();
    let mut started = false;
    for div in [100, 10, 1] {
        let d = (e / div % 10) as u8;
        if started || d != 0 || div == 1 {
            put(b'0' + d);
            started = true;
        }
    }
    w.write_all(&out[..n])
}

/// The significant digits of Ryū's text of a finite nonzero number (no
/// leading or trailing zeros; at most 17) and the position of the decimal
/// point: the number is ±0.d₁d₂… × 10^point.
fn shortest_digits(text: &str) -> (Digits, i32) {
    let text = text.trim_start_matches('-');
    let (mantissa, exp) = match text.split_once('e') {
        Some((m, e)) => (m, e.parse::<i32>().unwrap_or(0)),
        None => (text, 0),
    };
    let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    let mut digits = Digits::default();
    let mut point = int.len() as i32 + exp;
    for b in int.bytes().chain(frac.bytes()) {
        if b == b'0' && digits.len == 0 {
            point -= 1;
        } else {
            digits.push(b);
        }
    }
    while digits.len > 0 && digits.buf[digits.len - 1] == b'0' {
        digits.len -= 1;
    }
    (digits, point)
}

/// Up to 24 ASCII digits (Ryū's text of a double holds at most 17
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

/// A CSV file written to `<name>.partial` and renamed on success, so a
/// reader never sees a torn file.
pub struct CsvOut {
    w: BufWriter<File>,
    tmp: PathBuf,
    dest: PathBuf,
}

impl CsvOut {
    /// Creates `<dest>.partial` and writes the header: the simulate columns,
    /// then the elastic DOF names.
    pub fn create(dest: &Path, dof_names: &[String]) -> anyhow::Result<Self> {
        let tmp = partial_path(dest);
        let f = File::create(&tmp)
            .with_context(|| format!("cannot create output {}", tmp.display()))?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        write!(w, "t,phi,omega,alpha,psi,slider_x,slider_v,torque,mid_defl")?;
        for n in dof_names {
            write!(w, ",{n}")?;
        }
        writeln!(w)?;
        Ok(CsvOut {
            w,
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// Appends one state.
    pub fn row(&mut self, s: &State) -> anyhow::Result<()> {
        let w = &mut self.w;
        let head = [
            s.time, s.phi, s.omega, s.alpha, s.psi, s.slider_x, s.slider_v, s.torque, s.mid_defl,
        ];
        head.iter()
            .chain(&s.elastic)
            .enumerate()
            .try_for_each(|(i, &v)| {
                if i > 0 {
                    w.write_all(b",")?;
                }
                write_number(w, v)
            })
            .and_then(|_| writeln!(w))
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

    /// Moves the bar.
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
        self.bar.set_position(pos);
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
            write_number(&mut buf, v).unwrap();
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

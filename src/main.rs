//! The `flexcrank` command line.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    if let Some(missing) = missing_cpu_features() {
        eprintln!(
            "flexcrank: this build targets x86-64-v3 (.cargo/config.toml) and this CPU lacks \
             {missing}; build for it with RUSTFLAGS='-C target-cpu=x86-64' cargo build --release \
             (the same results, ~6 % slower)"
        );
        return ExitCode::from(2);
    }
    cli::run()
}

/// The instruction-set extensions this build was compiled to use that the
/// CPU does not have, if any (checked before any numerical code runs).
fn missing_cpu_features() -> Option<String> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut missing = Vec::new();
        macro_rules! need {
            ($($f:tt),*) => {$(
                if cfg!(target_feature = $f) && !std::arch::is_x86_feature_detected!($f) {
                    missing.push($f);
                }
            )*};
        }
        need!("avx", "avx2", "fma", "bmi1", "bmi2", "lzcnt", "movbe", "f16c");
        if !missing.is_empty() {
            return Some(missing.join(", "));
        }
    }
    None
}

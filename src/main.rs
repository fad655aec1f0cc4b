//! `svm-insert`: the command-line front end; all the work is in the library.
use clap::error::ErrorKind;
use clap::Parser;

fn main() {
    // First, before any thread: the command's work runs in a forked worker, so that it returns
    // before its memory is released (svm_insert::cli::detach).
    let reporter = svm_insert::cli::detach::detach();
    // `SVM_INSERT_TIMINGS=1`: stage timings on standard error (svm_insert::timing).
    svm_insert::timing::record_main_entry();
    let t0 = std::time::Instant::now();
    // Before any thread starts (it sets an environment variable): give the Vulkan stack a
    // private runtime directory when the environment has none, so that it prints nothing of its
    // own on standard error (`svm_insert::render::runtime_dir` explains why). Failing to make one
    // costs only that noise, so the run goes on.
    let runtime_dir = svm_insert::render::ensure_runtime_dir().unwrap_or(None);
    // Also before any thread: libtorch's OpenMP threads sleep rather than spin when idle.
    svm_insert::torch::prefer_passive_openmp();
    let code = run();
    drop(runtime_dir);
    svm_insert::timing::record("main-total", t0.elapsed().as_secs_f64() * 1e3);
    // Every output is written: the command returns with `code` now.
    if let Some(r) = reporter {
        r.report(code);
    }
    // Skips libtorch's teardown when a model ran (svm_insert::torch::exit).
    svm_insert::torch::exit(code);
}

/// Parse and run; the process exit code.
fn run() -> i32 {
    let cli = match svm_insert::cli::Cli::try_parse() {
        Ok(c) => c,
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => {
            // Prints the help or version; exit code 0.
            let _ = e.print();
            return 0;
        }
        Err(e) => {
            // One line, like every other error; `--help` has the details.
            eprintln!(
                "svm-insert: {} (see --help)",
                svm_insert::cli::one_line_clap_error(&e.render().to_string())
            );
            return 2;
        }
    };
    match svm_insert::cli::run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("svm-insert: error: {e}");
            e.exit_code()
        }
    }
}

//! `svm-insert`: the command-line front end; all the work is in the library.
use clap::Parser;

fn main() {
    let cli = svm_insert::cli::Cli::parse();
    if let Err(e) = svm_insert::cli::run(cli) {
        eprintln!("svm-insert: error: {e}");
        std::process::exit(e.exit_code());
    }
}

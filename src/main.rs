//! `svm-insert`: the command-line front end; all the work is in the library.
use clap::error::ErrorKind;
use clap::Parser;

fn main() {
    let cli = match svm_insert::cli::Cli::try_parse() {
        Ok(c) => c,
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => {
            e.exit()
        }
        Err(e) => {
            // One line, like every other error; `--help` has the details.
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!(
                "svm-insert: {} (see --help)",
                first.trim_start_matches("error: ")
            );
            std::process::exit(2);
        }
    };
    if let Err(e) = svm_insert::cli::run(cli) {
        eprintln!("svm-insert: error: {e}");
        std::process::exit(e.exit_code());
    }
}

//! `robot-agent`: see the `robot_cli` library.

fn main() -> std::process::ExitCode {
    robot_cli::main()
}

//! The tests' Python: the virtual environment that `tests/setup-python` creates.

use std::path::PathBuf;
use std::process::Command;

/// The interpreter the tests run their Python scripts with: `ERGOSTREAM_TEST_PYTHON` if
/// set, else `target/pyenv/bin/python` (made by `tests/setup-python`).
pub fn python_path() -> PathBuf {
    if let Some(p) = std::env::var_os("ERGOSTREAM_TEST_PYTHON").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/pyenv/bin/python");
    assert!(
        venv.exists(),
        "no test Python at {}: run tests/setup-python first (it creates target/pyenv \
         and installs tests/requirements.txt), or set ERGOSTREAM_TEST_PYTHON",
        venv.display()
    );
    venv
}

/// A command running the tests' Python.
pub fn python() -> Command {
    Command::new(python_path())
}

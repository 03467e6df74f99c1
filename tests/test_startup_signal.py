"""A Ctrl-C or SIGTERM while `ease` is still importing its commands: exit 130 and one line, never a traceback."""

import signal
import subprocess
import sys
import textwrap

import pytest


@pytest.mark.parametrize("sig, said", [(signal.SIGINT, "ease: interrupted"), (signal.SIGTERM, "ease: terminated")])
def test_a_signal_during_the_imports_is_one_line_and_exit_130(sig, said):
    # the signal is sent just as the console script starts importing the commands (ease_cli.cli)
    code = textwrap.dedent(f"""
        import builtins, os, signal, sys
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal (a job run with & ignores it)
        sys.argv = ["ease", "--version"]
        real = builtins.__import__
        def importing(name, *args, **kwargs):
            if name == "cli" and args and (args[0] or {{}}).get("__name__") == "ease_cli.entry":
                os.kill(os.getpid(), {int(sig)})
            return real(name, *args, **kwargs)
        builtins.__import__ = importing
        from ease_cli.entry import main
        main()
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 130, (r.returncode, r.stdout, r.stderr)
    assert r.stderr.strip() == said and "Traceback" not in r.stderr and "ease, version" not in r.stdout


def test_the_console_script_and_python_m_start_from_the_same_entry():
    from pathlib import Path

    import tomllib

    root = Path(__file__).resolve().parents[1]
    scripts = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["ease"] == "ease_cli.entry:main"
    assert "from .entry import main" in (root / "ease_cli" / "__main__.py").read_text()
    r = subprocess.run([sys.executable, "-m", "ease_cli", "--version"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "ease" in r.stdout, r.stderr

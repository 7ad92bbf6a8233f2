"""The README's library example runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_library_example_runs(capsys):
    text = README.read_text()
    block = re.search(r"## Library API\n\n```python\n(.*?)```", text, re.S).group(1)
    assert re.findall(r"^(?:from|import) .*", block, re.M) == ["import toknet_bench as tb"]
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == ["exact", "exact-90", "rnn-nt"]
    status = {line.split()[0]: line.split()[1] for line in out}
    assert status["exact"] == "completed"


def test_quick_start_is_two_commands_and_ci_runs_the_test_command():
    text = README.read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```bash\n(.*?)\n```", quick, re.S)
    assert len(commands) == 2 and all("\n" not in c for c in commands)
    ci = (README.parent / ".ci" / "run").read_text()
    assert commands[1] in ci

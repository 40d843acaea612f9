"""pipeline.cli.main, in-process: help of every command, usage errors, user errors and Ctrl-C as exit codes.

The end-to-end subprocess runs of `python -m pipeline` live beside the commands they exercise
(test_render_job, test_lens, ...); here main() is called directly, so each case costs milliseconds.
"""
from __future__ import annotations

import re

import pytest

import pipeline
from pipeline.cli import demo
from pipeline.cli.main import COMMANDS, build_parser, main
from pipeline.scene.loader import load_scene


def _help_entries(text: str) -> list[str]:
    """The option entries of an argparse help text, each joined onto one line."""
    entries: list[str] = []
    continued = False
    for line in text.splitlines():
        if line.startswith("  -"):
            entries.append(line.strip())
        elif continued and line.startswith("      "):
            entries[-1] += " " + line.strip()
        continued = bool(entries) and (line.startswith("  -") or (continued and line.startswith("      ")))
    return entries


@pytest.mark.parametrize("command", ["", *COMMANDS])
def test_every_command_prints_its_help_and_exits_0(command, capsys):
    argv = [command, "--help"] if command else ["--help"]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: camloop {command}".rstrip())
    entries = _help_entries(out)
    assert entries, out
    for entry in entries:
        # A default is said once, and never as a non-value (None, or True/False of an on/off flag).
        assert len(re.findall(r"\(default", entry)) <= 1, entry
        assert not re.search(r"\(default:? (None|True|False)\)", entry), entry


def test_top_level_help_lists_every_command_and_nothing_else(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    listed = re.findall(r"^    (\w+)", out, flags=re.MULTILINE)
    assert listed == list(COMMANDS)


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"camloop {pipeline.__version__}"


def test_no_command_prints_help_on_stderr_and_exits_2(capsys):
    assert main([]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "usage: camloop" in captured.err


@pytest.mark.parametrize("argv", [["render", "scene.yaml"], ["render", "--bogus"], ["nosuchcommand"]])
def test_bad_usage_is_one_line_on_stderr_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("camloop: ") and "camloop --help" in err


def test_a_missing_scene_file_is_one_line_naming_it_exit_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "seq"
    assert main(["render", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("camloop: ") and "missing.yaml" in err
    assert not out.exists()


def test_ctrl_c_in_a_command_exits_130_with_a_resume_hint(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    # register() binds the command's run() when the parser is built, so patch it before main().
    monkeypatch.setattr("pipeline.cli.render.run", interrupted)
    assert main(["render", "scene.yaml", "--out", "seq"]) == 130
    assert capsys.readouterr().err == "camloop: interrupted; run again with --resume to finish\n"


def test_demo_writes_to_outputs_demo_relative_to_the_current_folder():
    args = build_parser().parse_args(["demo"])
    assert args.out == "outputs/demo"


@pytest.mark.slow
def test_demo_scene_is_package_data_with_its_meshes_beside_it():
    with demo.default_scene() as scene_yaml:
        assert scene_yaml.name == "scene.yaml" and scene_yaml.is_file()
        scene = load_scene(scene_yaml)
        assert len(scene.meshes) == 8
        assert all(mesh.mesh.faces.shape[0] > 0 for mesh in scene.meshes)

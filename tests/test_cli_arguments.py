"""Bad seeds and output paths are refused by argparse, before any work is done."""

import pytest

from conav_drake.cli import main


@pytest.fixture
def paths(tmp_path):
    (tmp_path / "a_file").write_text("")
    (tmp_path / "a_dir.json").mkdir()
    return tmp_path


CASES = [
    (["evaluate", "--policy", "straight", "--scenario", "circle_crossing", "--seed", "-1"],
     "argument --seed: must be an integer >= 0, got '-1'"),
    (["train", "--model", "v1", "--out", "{tmp}/run", "--seed", "x"], "argument --seed: must be an integer >= 0, got 'x'"),
    (["reproduce", "--table", "1", "--seed", "-3"], "argument --seed: must be an integer >= 0, got '-3'"),
    (["simulate", "--seed", "-2"], "argument --seed: must be an integer >= 0, got '-2'"),
    (["evaluate", "--policy", "straight", "--scenario", "circle_crossing", "--humans", "-3"],
     "argument --humans: must be an integer in [0, 500], got '-3'"),
    (["simulate", "--humans", "x"], "argument --humans: must be an integer in [0, 500], got 'x'"),
    (["train", "--model", "v1", "--out", "{tmp}/run", "--humans", "501"],
     "argument --humans: must be an integer in [0, 500], got '501'"),
    (["evaluate", "--policy", "straight", "--scenario", "circle_crossing", "--json", "{tmp}/a_dir.json"],
     "argument --json: {tmp}/a_dir.json is a directory, not a file"),
    (["reproduce", "--table", "2", "--markdown", "{tmp}/a_dir.json"], "argument --markdown: {tmp}/a_dir.json is a directory"),
    (["simulate", "--plot", "{tmp}/plot.txt"], "argument --plot: must end in one of ['.png', '.svg', '.pdf', '.jpg'"),
    (["simulate", "--html", "{tmp}/replay.htm"], "argument --html: must end in one of ['.html'], got"),
    (["walk", "--plot", "{tmp}/walk.gif"], "argument --plot: must end in one of ['.png', '.svg', '.pdf'"),
    (["train", "--model", "v1", "--out", "{tmp}/a_file"], "argument --out: {tmp}/a_file is a file, not a directory"),
    (["ablate", "--output-dir", "{tmp}/a_file"], "argument --output-dir: {tmp}/a_file is a file, not a directory"),
    (["diagram", "--out", "{tmp}/a_file"], "argument --out: {tmp}/a_file is a file, not a directory"),
    # A folder that cannot be made fails here, not when the results are written after the work.
    (["evaluate", "--policy", "straight", "--scenario", "circle_crossing", "--json", "{tmp}/a_file/e.json"],
     "argument --json: {tmp}/a_file/e.json: {tmp}/a_file is a file, not a directory"),
    (["simulate", "--html", "{tmp}/a_file/deeper/s.html"], "argument --html: {tmp}/a_file/deeper/s.html: {tmp}/a_file is a file"),
    (["ablate", "--output-dir", "{tmp}/a_file/x"], "argument --output-dir: {tmp}/a_file/x: {tmp}/a_file is a file"),
    (["train", "--model", "v1", "--out", "{tmp}/a_file/run"], "argument --out: {tmp}/a_file/run: {tmp}/a_file is a file"),
    (["ablate", "--ray", ""], "argument --ray: must be 'local', 'auto', HOST:PORT or ray://HOST:PORT, got ''"),
    (["ablate", "--ray", "http://x"], "argument --ray: must be 'local', 'auto', HOST:PORT"),
    (["diagram", "--name", "../escaped"], "argument --name: must be a file name stem"),
    (["diagram", "--name", ""], "argument --name: must be a file name stem"),
    (["simulate", "--filter", "--no-filter"], "argument --no-filter: not allowed with argument --filter"),
    (["simulate", "--no-stop", "--stop"], "argument --stop: not allowed with argument --no-stop"),
    (["simulate", "--html", "{tmp}/r.html", "--no-html"], "argument --no-html: not allowed with argument --html"),
]


@pytest.mark.parametrize(("argv", "message"), CASES, ids=[" ".join(a[:1] + a[-2:]) for a, _ in CASES])
def test_refused_before_any_work(paths, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main([arg.replace("{tmp}", str(paths)) for arg in argv])
    assert exit_info.value.code == 2
    assert message.replace("{tmp}", str(paths)) in capsys.readouterr().err


def test_every_plot_format_offered_is_one_matplotlib_writes():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from conav_drake.commands import PLOT_SUFFIXES

    supported = plt.figure().canvas.get_supported_filetypes()
    assert {suffix[1:] for suffix in PLOT_SUFFIXES} <= set(supported)


@pytest.mark.parametrize(("flags", "message"), [
    (["--episodes", "0"], "--episodes: must be in [1, 10000000], got 0"),
    (["--batch", "0"], "--batch: must be in [1, 4096], got 0"),
])
def test_evaluate_names_a_bad_count_in_one_line(capsys, flags, message):
    assert main(["evaluate", "--policy", "straight", "--scenario", "circle_crossing", *flags]) == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error


def test_a_broken_link_on_an_output_path_is_refused(tmp_path, capsys):
    (tmp_path / "gone").symlink_to(tmp_path / "no_such_target")
    with pytest.raises(SystemExit):
        main(["evaluate", "--policy", "straight", "--scenario", "circle_crossing", "--json", f"{tmp_path}/gone/e.json"])
    assert f"{tmp_path}/gone is a broken symbolic link" in capsys.readouterr().err


def test_ablate_checks_the_configs_output_dir_before_the_grid_runs(tmp_path, capsys):
    (tmp_path / "a_file").write_text("")
    config = tmp_path / "grid.yaml"
    config.write_text(f"policies: [straight]\nfilters: ['off']\nstops: ['off']\nhumans: [1]\n"
                      f"scenarios: [circle_crossing]\nepisodes: 1\noutput_dir: {tmp_path}/a_file/out\n")
    assert main(["ablate", "--config", str(config)]) == 2
    error = capsys.readouterr().err
    assert f"output_dir: {tmp_path}/a_file/out: {tmp_path}/a_file is a file, not a directory" in error
    assert "Traceback" not in error


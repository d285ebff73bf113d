"""``cpgblocks ssp export --model M --name N`` of a user model (flat and nested), simulated by
fmpy and by the project's master, which must agree."""

import re
import zipfile

import pytest
from model_refs import MATSUOKA, cli


@pytest.mark.parametrize("nested", [False, True])
def test_ssp_export_of_a_user_model(capsys, tmp_path, nested):
    rc, out, err = cli(["ssp", "export", "--model", MATSUOKA, "--name", "Matsuoka", "--set",
                        "osc.a=1.7", "--out", str(tmp_path), *(["--nested"] if nested else [])],
                       capsys)
    assert rc == 0, err
    path = tmp_path / "Matsuoka.ssp"
    assert out.split() == [str(path)]
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        assert "SystemStructure.ssd" in names
        assert any(re.fullmatch(r"resources/HalfCentre.*\.fmu", n) for n in names)
        if nested:  # the parameter set on the command line travels as an SSV binding
            ssv = zf.read("resources/parameters/osc.ssv").decode()
            assert re.search(r'name="[^"]*\.a">\s*<ssv:Real value="1.7"', ssv), ssv
    rc, out, err = cli(["ssp", "simulate", str(path), "--t-end", "2"], capsys)
    assert rc == 0, err
    gap = float(re.search(r"max \|fmpy - cpgblocks\| = (\S+)", out).group(1))
    assert gap <= 1e-12


@pytest.mark.parametrize(("args", "message"), [
    (["--model", MATSUOKA], "needs --name N"),
    (["--model", MATSUOKA, "--name", "1x"], "must be an identifier"),
    (["JointCPG", "--model", MATSUOKA, "--name", "M"], "not both"),
    (["JointCPG", "--name", "M"], "go with --model MODEL"),
    (["Nope"], "unknown name 'Nope'"),
])
def test_ssp_export_usage_errors(capsys, tmp_path, args, message):
    rc, _, err = cli(["ssp", "export", *args, "--out", str(tmp_path)], capsys)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1

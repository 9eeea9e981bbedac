"""The CLI's pre-check of a sweep (softgrasp/__main__.py ``_precheck``): a swept value applied to the composed
base as composing with it would (issue 17), refused in one line naming it."""

from __future__ import annotations

import pytest


def test_the_precheck_applies_a_swept_value_as_composing_would(capsys):
    """``run --multirun n=3,4,abc``: the third value refused in one line, naming it, before any job."""
    from softgrasp.__main__ import _precheck
    from softgrasp.config import register_configs

    register_configs()  # as the CLI does before its pre-check (alone, this test had no schemas)
    with pytest.raises(SystemExit) as e:
        _precheck(["--multirun", "n=3,4,abc", "k2=0.1,0.2,0.3"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softgrasp: error: in the sweep, n=abc: ")
    assert "could not be converted to Integer" in err[0]
    _precheck(["--multirun", "n=3,4,5", "k2=0.1,0.2,0.3"])  # good values pass
    with pytest.raises(SystemExit):
        _precheck(["--multirun", "k2=0.1,0.2,0.3", "object=rect_prism,tri_prism,nosuch"])
    assert "object=nosuch" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a bad value after good ones of the same key, set on one copy in turn
        _precheck(["--multirun", "object.pose.yaw_deg=0,10,20,x", "k2=0.1,0.2"])
    assert "in the sweep, object.pose.yaw_deg=x" in capsys.readouterr().err


@pytest.mark.parametrize("argv,starts", [
    (["--multirun", "n=12,"], "softgrasp: error: override 'n=12,': "),  # Hydra's parser alone named a token
    (["n=12,"], "softgrasp: error: override 'n=12,': "),
    (["--multirun", "k2=0.1,0.2", "n=[1"], "softgrasp: error: override 'n=[1': "),
    (["--multirun", "n=abc,12"], "softgrasp: error: in the sweep: "),  # the first value fails in the base
])
def test_an_override_the_parser_cannot_read_is_named(capsys, argv, starts):
    from softgrasp.__main__ import _precheck
    from softgrasp.config import register_configs

    register_configs()
    with pytest.raises(SystemExit) as e:
        _precheck(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(starts), err

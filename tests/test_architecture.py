"""The layering of issue 20, asserted on the code as it is (benchmarks/census.py computes it):
packages import only downwards (core, problems, transcription, verify, families, sweeps),
the upper packages call the direct half's modules and never infrastructure (which is in
core), no module cycle inside a package, and the cruise's names stay in problems/cruise*."""
import importlib.util
import os

import pytest

from .conftest import ROOT


@pytest.fixture(scope="module")
def census():
    spec = importlib.util.spec_from_file_location("census", os.path.join(ROOT, "benchmarks", "census.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def result(census):
    return census.census()


def test_core_imports_nothing_else_of_the_project(result):
    assert not [b for a, bs in result["graph"].items() if a.startswith("core") for b in bs
                if not b.startswith("core")]


def test_no_package_imports_a_higher_one(result):
    assert result["upward"] == []


def test_the_upper_packages_use_only_the_direct_halfs_modules_of_transcription(result):
    assert result["infrastructure"] == []


def test_no_module_cycle_inside_a_package(result):
    assert result["cycles"] == []


def test_no_cruise_name_outside_its_own_files(result):
    assert result["cruise_names"] == []


def test_the_census_sees_what_it_forbids(census, tmp_path, monkeypatch):
    """The rules catch each kind of fault: a copy of the packages with an upward import, a
    cycle, a call into infrastructure and a cruise name in generic code."""
    import shutil
    for pkg in census.LAYERS:
        shutil.copytree(os.path.join(ROOT, pkg), tmp_path / pkg)
    with open(tmp_path / "core" / "interrupt.py", "a") as fh:
        fh.write("\nfrom verify import api\n")
    with open(tmp_path / "families" / "members.py", "a") as fh:
        fh.write("\nfrom .parameter import ParameterFamilyResult\n")
    (tmp_path / "transcription" / "extra_util.py").write_text("X = 1\n")
    with open(tmp_path / "sweeps" / "store.py", "a") as fh:
        fh.write("\nfrom transcription.extra_util import X\npeak_altitude_mach = X\n")
    monkeypatch.setattr(census, "ROOT", str(tmp_path))
    c = census.census()
    assert ("core.interrupt", "verify.api") in c["upward"]
    assert any(cyc[0] in ("families.members", "families.parameter") for cyc in c["cycles"])
    assert ("sweeps.store", "transcription.extra_util") in c["infrastructure"]
    assert any(name == "peak_altitude_mach" for _, _, name in c["cruise_names"])


@pytest.mark.parametrize("package", ["transcription", "verify", "families", "sweeps", "problems"])
def test_every_public_name_of_a_package_resolves(package):
    """The packages' lazy public names point at modules that exist (a module moved to core
    left `from transcription import save_solution` pointing at nothing)."""
    import importlib
    mod = importlib.import_module(package)
    for name in mod.__all__:
        assert getattr(mod, name) is not None, (package, name)

"""benchmarks/common.py: the hardware line every result carries, and what a result file
records of how it was measured."""

import json

import pytest

from benchmarks import common

AVX2_EPYC = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model name\t: AMD EPYC
flags\t\t: fpu sse sse2 avx fma avx2 bmi2

processor\t: 1
cpu family\t: 23
model name\t: AMD EPYC
flags\t\t: fpu sse sse2 avx fma avx2 bmi2
"""

AVX512_EPYC = AVX2_EPYC.replace("23", "26").replace("avx2", "avx2 avx512f avx512_bf16 avx_vnni")


def test_the_cpu_line_tells_two_cpus_of_one_model_name_apart():
    assert common.describe_cpu(AVX2_EPYC) == "AMD EPYC (family 23; AVX2)"
    assert common.describe_cpu(AVX512_EPYC) == "AMD EPYC (family 26; AVX2, AVX-512, AVX512-BF16)"


def test_the_cpu_line_reads_the_first_processor_only():
    # The second block's flags would add AMX-BF16 if they were read.
    text = AVX2_EPYC + "\nprocessor\t: 2\nmodel name\t: Other\nflags\t: amx_bf16 avx2\n"
    assert common.describe_cpu(text) == "AMD EPYC (family 23; AVX2)"


def test_the_cpu_line_says_when_no_extension_is_there_and_none_without_a_model():
    bare = "processor\t: 0\nmodel name\t: Some CPU\nflags\t: fpu sse\n"
    assert common.describe_cpu(bare) == "Some CPU (no AVX2)"
    assert common.describe_cpu("processor\t: 0\nflags\t: avx2\n") is None


def test_a_result_keeps_the_xla_flags_it_was_measured_under(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path))
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_onednn=true")
    with open(common.write_result("flagged", {"ms": 1.0})) as f:
        flagged = json.load(f)
    monkeypatch.delenv("XLA_FLAGS")
    with open(common.write_result("plain", {"ms": 1.0})) as f:
        plain = json.load(f)
    assert flagged["xla_flags"] == "--xla_cpu_use_onednn=true"
    assert flagged["ms"] == 1.0 and flagged["hardware"] == plain["hardware"]
    assert "xla_flags" not in plain


def test_a_variant_entry_splits_into_its_preset_and_its_settings_as_written():
    assert common.split_variant("default", "--presets") == ("default", [])
    assert common.split_variant("crossq:actor_hidden=64x64;batch_size=128;", "--variants") == (
        "crossq",
        [("actor_hidden", "64x64"), ("batch_size", "128")],
    )
    for spec, item in (("default:batch_size", "'batch_size'"), ("default:=2", "'=2'")):
        with pytest.raises(ValueError) as error:
            common.split_variant(spec, "--variants")
        assert str(error.value) == f"--variants {spec!r}: {item} is not field=value"


def test_the_update_benchmark_reads_a_variant_into_a_typed_config():
    from benchmarks import ddpg_update

    config = ddpg_update.parse_variant("default:actor_hidden=64x64;batch_size=128;twin_critics=0")
    assert (config.preset, config.actor_hidden, config.batch_size) == ("default", (64, 64), 128)
    assert config.twin_critics is False
    assert config.critic_hidden == (128, 128)  # the preset's, untouched


@pytest.mark.parametrize(
    "spec, complaint",
    [
        ("nope", "'nope' is not a DDPG preset (one of"),
        ("default:foo=1", "'foo' is not a DDPG setting"),
        ("default:batch_size=x", "batch_size='x' is not int"),
        ("default:actor_hidden=64xa", "actor_hidden='64xa' is not NxN widths"),
        ("default:batch_size=-3", "batch-size=-3 is invalid: must be a positive integer"),
    ],
)
def test_a_bad_update_variant_is_one_line_naming_its_entry(spec, complaint):
    from benchmarks import ddpg_update

    with pytest.raises(ValueError) as error:
        ddpg_update.parse_variant(spec)
    message = str(error.value)
    assert message.startswith(f"--variants {spec!r}: {complaint}")
    assert "\n" not in message


def test_the_update_benchmark_exits_2_on_a_bad_variant_before_building(monkeypatch, capsys):
    from benchmarks import ddpg_update

    def refuse_build(*args):
        raise AssertionError("built a variant after a bad entry")

    monkeypatch.setattr(ddpg_update, "build", refuse_build)
    monkeypatch.setattr("sys.argv", ["ddpg_update.py", "--variants", "default,default:foo=1"])
    with pytest.raises(SystemExit) as exit_:
        ddpg_update.main()
    assert exit_.value.code == 2
    assert (
        capsys.readouterr().err
        == "error: --variants 'default:foo=1': 'foo' is not a DDPG setting\n"
    )

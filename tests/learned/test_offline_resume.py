"""`eor train` resumes: a run continued from its checkpoint equals an uninterrupted one, and a run directory is
continued only with the settings, model and data it was made with (anything else is refused, naming it)."""

from __future__ import annotations

import json

import pytest
import torch

from agents.common.provenance import code_version, start_record
from agents.mbpo import MBPO
from agents.offline import final_scores, train_offline

from .conftest import DATASET_ID
from .conftest import metric_rows as _rows
from .conftest import tiny_offline_spec as _spec


def test_same_seed_same_metrics_and_resume_extends(dataset, tiny_model, tmp_path, monkeypatch):
    a = train_offline(_spec("mopo", tiny_model), tmp_path / "a")
    b = train_offline(_spec("mopo", tiny_model), tmp_path / "b")
    assert _rows(a) == _rows(b)
    assert _rows(train_offline(_spec("mopo", tiny_model, seed=1), tmp_path / "b")) != _rows(a)
    first_two, trained, real_epoch = (a / "metrics.csv").read_text(), [], MBPO.train_epoch
    monkeypatch.setattr(MBPO, "train_epoch",
                        lambda self, *args, **kw: trained.append((self.epoch + 1, (a / "policy.pt").exists()))
                        or real_epoch(self, *args, **kw))
    longer = train_offline(_spec("mopo", tiny_model, epochs=3), tmp_path / "a")  # same run dir, extended
    assert longer == a and len(final_scores(a)) == 3
    # from the checkpoint: only the new epoch was trained, with the 2-epoch policy.pt gone (a kill then leaves none)
    assert trained == [(3, False)] and (a / "policy.pt").is_file()
    assert (a / "metrics.csv").read_text().startswith(first_two)  # epochs 1-2's rows (timings too) kept
    starts = json.loads((a / "spec.json").read_text())["computed_with"]  # resumed as started: one start listed
    assert starts == [start_record("cpu", 1)] and starts[0]["code"] == code_version()
    before = torch.get_num_threads()
    try:
        train_offline(_spec("mopo", tiny_model, epochs=4), tmp_path / "a", threads=2)  # another count: listed
    finally:
        torch.set_num_threads(before)  # the process's count, for the tests after this one
    assert json.loads((a / "spec.json").read_text())["computed_with"] == [start_record("cpu", 1),
                                                                         start_record("cpu", 2)]


def test_a_damaged_checkpoint_leaves_the_runs_spec_json_as_it_was(dataset, tiny_model, tmp_path):
    """spec.json (and a finished run's policy) change only once the checkpoint has loaded."""
    run = train_offline(_spec("bc", tiny_model, epochs=1), tmp_path)
    before = {n: (run / n).read_bytes() for n in ("spec.json", "policy.pt")}
    (run / "checkpoint.pt").write_bytes(b"\x80junk")
    with pytest.raises(ValueError, match="checkpoint.pt is damaged"):
        train_offline(_spec("bc", tiny_model, epochs=2), tmp_path)
    assert {n: (run / n).read_bytes() for n in before} == before


def test_a_run_dir_with_other_settings_is_not_continued(dataset, tiny_model, tmp_path):
    other = tmp_path / "elsewhere" / tiny_model.name  # another model file with the same name: same run name
    other.parent.mkdir()
    other.write_bytes(tiny_model.read_bytes())
    train_offline(_spec("mbpo", tiny_model, epochs=1), tmp_path / "runs")
    with pytest.raises(ValueError, match="other settings.*model_path"):
        train_offline(_spec("mbpo", other, epochs=1), tmp_path / "runs")
    train_offline(_spec("mbpo", other, epochs=1), tmp_path / "runs", resume=False)  # --no-resume starts over


def test_a_resumed_run_refuses_a_changed_model_file_and_a_lost_spec(dataset, tiny_model, tmp_path):
    model = tmp_path / "m.pt"
    model.write_bytes(tiny_model.read_bytes())
    run = train_offline(_spec("mbpo", model, epochs=1), tmp_path / "runs")
    assert json.loads((run / "spec.json").read_text())["model_sha256"] is not None
    model.write_bytes(tiny_model.read_bytes() + b"\0")  # retrained in place (here: any other bytes)
    with pytest.raises(ValueError, match="trained in another learned model"):
        train_offline(_spec("mbpo", model, epochs=2), tmp_path / "runs")
    (run / "spec.json").unlink()
    with pytest.raises(ValueError, match="no readable spec.json"):
        train_offline(_spec("mbpo", model, epochs=2), tmp_path / "runs")
    (run / "spec.json").write_text("[]")  # JSON, but not a spec: named, not an AttributeError
    with pytest.raises(ValueError, match=r"no readable spec.json \(it holds a list, not a run's spec\)"):
        train_offline(_spec("mbpo", model, epochs=2), tmp_path / "runs")


def test_a_resumed_run_refuses_fewer_epochs_a_damaged_state_and_a_lost_log(dataset, tiny_model, tmp_path):
    import torch

    run = train_offline(_spec("mbpo", tiny_model, epochs=2), tmp_path)
    with pytest.raises(ValueError, match="trained 2 epochs, more than the 1 asked for: ask for at least 2"):
        train_offline(_spec("mbpo", tiny_model, epochs=1), tmp_path)  # once: "finished", spec.json saying 1
    assert json.loads((run / "spec.json").read_text())["epochs"] == 2
    metrics = (run / "metrics.csv").read_text()
    (run / "metrics.csv").unlink()
    with pytest.raises(ValueError, match="does not log the checkpoint's 2 epochs \\(it has 0 rows\\)"):
        train_offline(_spec("mbpo", tiny_model, epochs=3), tmp_path)
    (run / "metrics.csv").write_text(metrics)
    ckpt = torch.load(run / "checkpoint.pt", weights_only=False)
    torch.save({**ckpt, "mbpo": [1, 2]}, run / "checkpoint.pt")
    with pytest.raises(ValueError, match="checkpoint.pt is damaged: it holds no MBPO state"):
        train_offline(_spec("mbpo", tiny_model, epochs=3), tmp_path)


def test_a_resumed_run_refuses_other_data_under_the_same_dataset_id(dataset, other_episodes, tmp_path):
    import minari

    from .conftest import write_minari_dataset

    run = train_offline(_spec("sac-n", None, epochs=1), tmp_path)
    assert set(json.loads((run / "spec.json").read_text())["dataset_content"]) == {"exact", "floats"}
    minari.delete_dataset(DATASET_ID)
    write_minari_dataset(DATASET_ID, other_episodes)  # rebuilt from other episodes under the same id
    with pytest.raises(ValueError, match=f"trained on other data than {DATASET_ID} holds now: .*content differs"):
        train_offline(_spec("sac-n", None, epochs=2), tmp_path)
    assert len(final_scores(run)) == 1


def test_a_run_made_before_a_setting_existed_still_resumes(dataset, tiny_model, tmp_path):
    run = train_offline(_spec("mbpo", tiny_model, epochs=1), tmp_path)
    old = json.loads((run / "spec.json").read_text())
    del old["manual_grad"]  # a spec.json written before the field was added
    del old["dataset_content"]  # ... or before its data's content was recorded
    (run / "spec.json").write_text(json.dumps(old))
    assert train_offline(_spec("mbpo", tiny_model, epochs=2), tmp_path) == run
    assert len(final_scores(run)) == 2

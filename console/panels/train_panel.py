"""The Train tab: pick recordings, train in the background, compare, and switch models live.

Training runs in a `TrainingJob` thread; the console loop polls it each tick to move the
progress bar. One job at a time for the whole console: every browser shares this panel, and a
second Train click (from any client) while one runs is refused with a message saying so. The new and the current model are scored by the same protocol (leave-one-out)
on the same recordings, in one table and plot, with every recording left out and why; "Use
the new model" switches the engine without a restart. The shipped default model is always in
the model list, and the list marks the model in use.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser
import viser.uplot

from console.command_queue import QueuedEvent
from console.session import LiveSession
from console.storage.model_store import ModelEntry, ModelStore
from console.storage.training_job import EvaluationRow, TrainingJob, TrainingResult
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import list_recordings

SHIPPED_DEMOS_LABEL = "shipped demonstrations (25)"
IN_USE = "  ← in use"


class TrainPanel:
    """Recording choice, training progress, evaluation and the model switch.

    Args:
        gui: where to build (a tab).
        session: the live session (its model is "current").
        recordings_dir: the console's recordings folder.
        shipped_dir: the shipped demonstrations (always offered).
        store: where models are saved.
        guard: wraps a callback so an error reaches the clicking client as a notification.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        session: LiveSession,
        recordings_dir: Path,
        shipped_dir: Path,
        store: ModelStore,
        guard: Callable[[Callable[..., None]], Callable[..., None]],
    ) -> None:
        self.gui = gui
        self.extra_models: dict[str, HandoverModel] = {}  # models made in this session, not saved (label -> model)
        self.operator_chose = False  # a model was picked here (the console then stops choosing one per source)
        self.session = session
        self.recordings_dir = recordings_dir
        self.shipped_dir = shipped_dir
        self.store = store
        self.job: TrainingJob | None = None
        self._job_lock = threading.Lock()  # the check for a running job and the start are one step
        self.result: TrainingResult | None = None
        self._reported = False
        self._guard = guard
        self._use_shipped = gui.add_checkbox(f"Include {SHIPPED_DEMOS_LABEL}", initial_value=False)
        self._all = gui.add_checkbox("All my recordings", initial_value=True)
        self._picks_folder = gui.add_folder("My recordings", expand_by_default=True)
        with self._picks_folder:
            self._no_picks = gui.add_markdown(f"None yet in `{recordings_dir}`: record some in the Record tab.")
        self._picks: dict[str, viser.GuiCheckboxHandle] = {}
        self._paths: dict[str, Path] = {}  # always the same names as `_picks`
        self._lists_lock = threading.RLock()  # the two change together
        self._name = gui.add_text("Model name", initial_value="my_model")
        self._train = gui.add_button("Train", icon=viser.Icon.BARBELL)
        self._progress = gui.add_progress_bar(0.0, animated=False)
        self._stage = gui.add_markdown("")
        self._table = gui.add_markdown(
            "Train to compare the new model with the current one here (both scored leave-one-out on the same recordings)."
        )
        self._plot = gui.add_uplot(
            (np.array([10.0, 50.0, 80.0]), np.full(3, np.nan), np.full(3, np.nan)),
            (
                viser.uplot.Series(label="% of reach"),
                viser.uplot.Series(label="new", stroke="green", width=2),
                viser.uplot.Series(label="current", stroke="gray", width=2),
            ),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            axes=(viser.uplot.Axis(label="% of the reach observed"), viser.uplot.Axis(label="median error (m)")),
            title="integrated OTP error, both leave-one-out",
            aspect=1.6,
            visible=False,  # nothing to show before a training
        )
        self._use_new = gui.add_button("Use the new model", disabled=True)
        gui.add_divider()
        self._models = gui.add_dropdown("Models", ("(loading)",))
        self._use_selected = gui.add_button("Use the selected model")
        self._in_use = gui.add_markdown(f"In use: **{session.model.name}**")
        self.refresh_recordings()
        self.refresh_models()

        @self._train.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            self.start_training()

        @self._use_new.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            if self.result is None:
                raise ValueError("no newly trained model yet")
            self.operator_chose = True
            self.use(self.result.entry)

        @self._use_selected.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            chosen = self._models.value.removesuffix(IN_USE)
            self.operator_chose = True
            if chosen in self.extra_models:
                self.use_model(self.extra_models[chosen])
                return
            entry = next((e for e in self.store.entries() if self._label(e) == chosen), None)
            if entry is None:
                raise ValueError(f"model {chosen!r}: not found (the list was refreshed)")
            self.use(entry)

    # ------------------------------------------------------------------ lists
    def refresh_recordings(self) -> None:
        """Rebuild the tick boxes from the recordings folder (ticks kept by name)."""
        paths = list_recordings(self.recordings_dir) if self.recordings_dir.is_dir() else []
        names = [p.stem for p in paths]
        with self._lists_lock:
            self._no_picks.visible = not names
            if names == list(self._picks):
                self._paths = dict(zip(names, paths))
                return
            old_picks = self._picks
            picks: dict[str, viser.GuiCheckboxHandle] = {}
            with self._picks_folder:
                for name in names:
                    picks[name] = self.gui.add_checkbox(name, initial_value=old_picks[name].value if name in old_picks else True)
            # Both at once: `chosen_recordings` never sees a name without its tick box.
            self._picks, self._paths = picks, dict(zip(names, paths))
            for handle in old_picks.values():
                handle.remove()

    def refresh_models(self) -> None:
        """The list: the shipped model, the trained ones, this session's; the one in use marked and selected."""
        entries = self.store.entries()
        in_use = self.session.model
        labels = [self._label(e) for e in entries] + list(self.extra_models)
        current = next((lbl for lbl, m in self.extra_models.items() if m is in_use), None)
        if current is None:
            current = next(
                (
                    self._label(e)
                    for e in entries
                    if not e.error and e.name == in_use.name and e.created == str(in_use.info.get("created", ""))
                ),
                None,
            )
        options = [lbl + IN_USE if lbl == current else lbl for lbl in labels]
        self._models.options = tuple(options) or ("(none)",)
        if current is not None:
            self._models.value = current + IN_USE
        self._in_use.content = f"In use: **{in_use.name}**"

    @staticmethod
    def _label(e: ModelEntry) -> str:
        if e.error:
            return f"{e.path.name} (unreadable: {e.error})"
        # The shipped model's own name says "shipped" already: the tag would repeat it, and the
        # dropdown cuts a long label off before its date.
        tag = " (shipped)" if e.is_default and "shipped" not in e.name.lower() else ""
        return f"{e.name}{tag} {e.created[:16].replace('T', ' ')}".strip()

    def chosen_recordings(self) -> list[Path]:
        with self._lists_lock:
            picks, mine = self._picks, list(self._paths.items())
        paths = [p for n, p in mine if self._all.value or picks[n].value]
        if self._use_shipped.value:
            paths += list_recordings(self.shipped_dir)
        return paths

    # ------------------------------------------------------------------ training
    def start_training(self) -> TrainingJob:
        """Start a training job; one at a time for every client of the console.

        Raises:
            ValueError: while a job runs (naming it and how far it is), or for too few recordings.
        """
        with self._job_lock:
            running = self.job
            if running is not None and not running.done:
                raise ValueError(
                    f"training {running.name!r} is already running ({running.progress * 100:.0f} %; one job at a time, "
                    "perhaps started from another browser): wait for it to finish"
                )
            paths = self.chosen_recordings()
            if len(paths) < 3:
                raise ValueError(
                    f"training needs at least 3 recordings, {len(paths)} chosen (record more or include the shipped demonstrations)"
                )
            sources = [self.recordings_dir, self.shipped_dir]
            self.job = TrainingJob(
                paths, self._name.value.strip(), self.store, self.session.model, current_sources=sources
            ).start()
            self._reported = False
        self._use_new.disabled = True
        self._stage.content = f"Training on {len(paths)} recordings …"
        return self.job

    def update(self) -> None:
        """Poll the job (called by the console loop)."""
        job = self.job
        if job is None or self._reported:
            return
        self._progress.value = 100.0 * job.progress
        self._stage.content = f"{job.stage} ({job.progress * 100:.0f} %)"
        if not job.done:
            return
        self._reported = True
        if job.error is not None:
            self._stage.content = f"**Training failed:** {job.error}"
            return
        result = job.result
        assert result is not None
        self.result = result
        self._stage.content = (
            f"Saved **{result.entry.name}** ({result.n_recordings} recordings, {result.seconds:.0f} s) to `{result.entry.path}`"
        )
        self._table.content = result.table()
        self._plot.visible = True
        self._plot.data = (
            100.0 * np.array(result.fractions),
            _integrated_row(result.new_rows, len(result.fractions)),
            _integrated_row(result.current_rows, len(result.fractions)),
        )
        self._use_new.disabled = False
        self.refresh_models()

    def use(self, entry: ModelEntry) -> None:
        self.use_model(self.store.load(entry))

    def use_model(self, model: HandoverModel) -> None:
        """Switch the engine to `model` and mark it in the list."""
        self.session.use_model(model)
        self.refresh_models()


def _integrated_row(rows: tuple[EvaluationRow, ...], n: int) -> np.ndarray:
    row = next((r for r in rows if r.estimate == "integrated"), None)
    return np.array(row.median_error_m, dtype=float) if row is not None else np.full(n, np.nan)


__all__ = ["IN_USE", "SHIPPED_DEMOS_LABEL", "TrainPanel"]

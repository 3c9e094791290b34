"""One progress view for a whole campaign: views/s and ETA over every run, runs done.

Wraps the render job's bar (:func:`swarmgen.pipeline.progress.progress_bar`: tqdm, or a
silent counter) and shows ``runs A/B`` after it.
"""

from __future__ import annotations

from ..pipeline.progress import progress_bar


class CampaignProgress:
    """Counts views (``update``, the render tasks' progress callback) and finished shards.

    ``remaining`` maps run id -> shards of that run still to render; ``runs_total`` is
    the campaign's run count (complete runs included).
    """

    def __init__(self, remaining: dict[str, int], runs_total: int, total_views: int, enabled: bool):
        self.remaining = dict(remaining)
        self.runs_total = runs_total
        self.runs_done = runs_total - sum(1 for n in self.remaining.values() if n > 0)
        self.bar = progress_bar(total_views, enabled)
        self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix_str(f"runs {self.runs_done}/{self.runs_total}")

    @property
    def n(self) -> int:
        """Views counted so far."""
        return self.bar.n

    def update(self, views: int) -> None:
        self.bar.update(views)

    def shard_done(self, rid: str) -> None:
        self.remaining[rid] -= 1
        if self.remaining[rid] == 0:
            self.runs_done += 1
            self._postfix()

    def close(self) -> None:
        self.bar.close()

"""One progress bar (tqdm) counting views, or a silent counter."""

from __future__ import annotations


class _Counter:
    """Counts like a bar (``.n``) without drawing anything."""

    n = 0

    def update(self, k: int) -> None:
        self.n += k

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, enabled: bool):
    """A tqdm bar over ``total`` views showing views/s and ETA, or a silent counter."""
    if not enabled:
        return _Counter()
    from tqdm import tqdm

    return tqdm(total=total, unit="view", dynamic_ncols=True, smoothing=0.1,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} views [{elapsed}<{remaining}, {rate_fmt}{postfix}]")

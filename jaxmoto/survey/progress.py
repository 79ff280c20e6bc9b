"""The progress reporter of a run: one for surveys (:func:`jaxmoto.run_survey`) and optimisations
(:func:`jaxmoto.optimize`), handed in as an object (``progress=``) or made from ``True``.

A run calls ``begin(total, ...)`` once its work is known, ``advance(n)`` as it goes,
``describe(text)`` while it says what holds it up (compiling the kernel), ``say(line)`` for a
message above the bar, and ``end()`` once (also after an error; idempotent).  :class:`Progress`
draws a tqdm bar on stderr; any object with these methods will do (a test's recorder, a GUI).
"""

from __future__ import annotations

import sys

__all__ = ["Progress", "reporter"]


class Progress:
    """A tqdm progress bar on stderr; :meth:`begin` starts a new bar, so one reporter serves
    several runs one after another."""

    def __init__(self):
        self.bar = None

    def begin(self, total: int, *, desc: str, unit: str = "it", initial: int = 0, **options) -> None:
        """Start a bar of ``total`` steps, ``initial`` of them already done.

        Parameters
        ----------
        total : int
            Steps of the whole run.
        desc : str
            The bar's label.
        unit : str
            What a step is (``"pt"``: a design/speed point; ``"it"``: an evaluation).
        initial : int
            Steps done before this run (a resumed survey's).
        **options
            Passed to :class:`tqdm.tqdm` (``unit_scale``, ``smoothing``).
        """
        from tqdm import tqdm

        self.end()
        self.bar = tqdm(total=total, initial=initial, unit=unit, desc=desc, **options)

    def advance(self, n: int = 1) -> None:
        """``n`` more steps done.

        Parameters
        ----------
        n : int
            Steps.
        """
        self.bar.update(n)

    def describe(self, desc: str) -> None:
        """Change the bar's label.

        Parameters
        ----------
        desc : str
            The new label.
        """
        self.bar.set_description(desc)

    def say(self, message: str) -> None:
        """Print ``message`` above the bar.

        Parameters
        ----------
        message : str
            One line.
        """
        self.bar.write(message, file=sys.stderr)

    def end(self) -> None:
        """Close the bar (idempotent)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def reporter(progress):
    """The reporter a run uses for its ``progress`` argument: ``True`` a new :class:`Progress`,
    ``False`` or ``None`` none, anything else itself (an object with :class:`Progress`'s methods).

    Parameters
    ----------
    progress : bool, Progress-like or None
        A run's ``progress=``.
    """
    if progress is True:
        return Progress()
    if progress is False or progress is None:
        return None
    if not all(callable(getattr(progress, m, None)) for m in ("begin", "advance", "describe", "say", "end")):
        raise TypeError(f"progress must be True, False or a reporter with begin, advance, describe, say and end "
                        f"(jaxmoto.survey.progress.Progress), got {progress!r}")  # fmt: skip
    return progress

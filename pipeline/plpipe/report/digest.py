"""The compact digest a report is drawn from, built block by block from the log's columns.

Every figure and table of the report needs only a bounded summary of the
log: min/max envelopes per display bucket (:mod:`plpipe.report.decimate`),
sums for the truth errors, the last row's biases, the times of a few named
samples and the path figure's span (:mod:`plpipe.report.path_view`). One pass
over consecutive blocks of the columns builds all of it, then the path
figure reads its span again (two periods of the motion in one slice; the
whole log, or a span too long for one slice, in blocks). Nothing of the log's length stays in
memory, so a forked drawing worker (:mod:`plpipe.report.worker`) gets the
digest at the cost of a few hundred kilobytes.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from plpipe.errors import InputError
from plpipe.io.columns import CHUNK_ROWS
from plpipe.io.overlap import read_ahead
from plpipe.report.decimate import (
    DISPLAY_BUCKETS,
    Band,
    BandBuilder,
    BlockBuckets,
    BlockCursor,
    BucketGrid,
    Envelope,
    EnvelopeBuilder,
)
from plpipe.report.inputs import ReportDocuments, ReportInputs, bias_columns_by_system
from plpipe.report.path_view import POSES_PER_PATH, FiniteSums, PathView, Source, streamed_path_view
from plpipe.report.rls_view import named_samples
from plpipe.report.style import MLE
from plpipe.report.timeline import Timeline
from plpipe.report.truth import ErrorSums, truth_on_samples

TRUE_X, TRUE_Y = "true_x", "true_y"  # source columns of the true position at the sample times [m]
WHEN = (("before", ""), ("after", "_corr"))  # column suffix of the positions before and after bias removal (Eq. 35)


@dataclass(frozen=True, kw_only=True)
class TruthDigest:
    """What the report shows of the errors against the simulated truth.

    Attributes
    ----------
    before, after : mapping of str to Envelope
        Envelope of every estimate's y error before and after bias removal [m].
    sums : mapping of str to (ErrorSums, ErrorSums)
        Error sums of every estimate before and after (the truth-error table).
    """

    before: Mapping[str, Envelope]
    after: Mapping[str, Envelope]
    sums: Mapping[str, tuple[ErrorSums, ErrorSums]]


@dataclass(frozen=True, kw_only=True)
class ReportDigest(ReportDocuments):
    """Everything the report of one experiment draws and tabulates, in memory bounded by the display buckets.

    Attributes
    ----------
    timeline : Timeline
        Sample count, first and last time, times of the samples the RLS view names.
    before, after : mapping of str to Envelope
        Envelope of every estimate's y before and after bias removal (Fig. 9, 10) [m].
    laser : Band
        Outline of the laser range of existence of the true y (Eq. 31) [m].
    biases : mapping of str to mapping of str to Envelope
        Envelope of every ``<system>_bias<j>`` column, system by system [rad].
    bias_at : mapping of str to mapping of int to float
        Value of every bias column at the named samples [rad].
    final_biases : mapping of str to float
        Every bias column after the last sample [rad].
    path : PathView
        The path figure's paths and ellipse poses.
    truth : TruthDigest or None
        Errors against the truth (simulated experiments only).
    """

    timeline: Timeline
    before: Mapping[str, Envelope]
    after: Mapping[str, Envelope]
    laser: Band
    biases: Mapping[str, Mapping[str, Envelope]]
    bias_at: Mapping[str, Mapping[int, float]]
    final_biases: Mapping[str, float]
    path: PathView
    truth: TruthDigest | None = None


@dataclass(frozen=True)
class ArraySource:
    """Whole columns in memory as a :class:`~plpipe.report.path_view.Source`, read in blocks of ``block_rows``."""

    columns: Mapping[str, np.ndarray]
    samples: int
    block_rows: int = CHUNK_ROWS

    def blocks(self, columns: Sequence[str]) -> Iterator[dict[str, np.ndarray]]:
        """Consecutive blocks of the columns (views)."""
        for start in range(0, self.samples, self.block_rows):
            yield self.rows(columns, start, start + self.block_rows)

    def rows(self, columns: Sequence[str], start: int, stop: int) -> dict[str, np.ndarray]:
        """Rows ``start`` to ``stop - 1`` of the columns (views)."""
        return {name: np.asarray(self.columns[name])[start:stop] for name in columns}


class _Pass:
    """The single pass over the log: envelopes, band, sums, named samples, the reference's x, the last row."""

    def __init__(self, grid: BucketGrid, estimates: Sequence[str], bias_columns: Sequence[str], named: set[int],
                 truth: bool) -> None:
        self.cursor = BlockCursor(grid)
        self.estimates, self.bias_columns, self.truth = tuple(estimates), tuple(bias_columns), truth
        self.named = np.asarray(sorted(named), dtype=np.int64)
        self.y = {when: {name: EnvelopeBuilder(grid) for name in estimates} for when, _ in WHEN}
        self.errors = {when: {name: EnvelopeBuilder(grid) for name in estimates} for when, _ in WHEN} if truth else {}
        self.sums = {when: {name: ErrorSums() for name in estimates} for when, _ in WHEN}
        self.band = BandBuilder(grid)
        self.biases = {column: EnvelopeBuilder(grid) for column in bias_columns}
        self.times: dict[int, float] = {}
        self.bias_at: dict[str, dict[int, float]] = {column: {} for column in bias_columns}
        self.final: dict[str, float] = {}
        self.reference_x = FiniteSums()

    def columns(self) -> list[str]:
        """The source columns the pass reads."""
        names = ["t", "yr_lo", "yr_hi", f"{self.estimates[0]}_x", *self.bias_columns]
        names += [f"{name}_y{suffix}" for _, suffix in WHEN for name in self.estimates]
        if self.truth:
            names += [TRUE_X, TRUE_Y] + [f"{name}_x{suffix}" for _, suffix in WHEN for name in self.estimates]
        return list(dict.fromkeys(names))

    def add(self, block: Mapping[str, np.ndarray]) -> None:
        """Take in one block of every column."""
        buckets = self.cursor.block(block["t"])
        for when, suffix in WHEN:
            for name in self.estimates:
                self.y[when][name].add(buckets, block[f"{name}_y{suffix}"])
        self.band.add(buckets, block["yr_lo"], block["yr_hi"])
        for column in self.bias_columns:
            self.biases[column].add(buckets, block[column])
            self.final[column] = float(block[column][-1])
        self._named(buckets.offset, block)
        self.reference_x = self.reference_x.add(block[f"{self.estimates[0]}_x"])
        if self.truth:
            self._truth(buckets, block)

    def _named(self, offset: int, block: Mapping[str, np.ndarray]) -> None:
        inside = self.named[(self.named >= offset) & (self.named < offset + block["t"].size)]
        for sample in inside.tolist():
            self.times[sample] = float(block["t"][sample - offset])
            for column in self.bias_columns:
                self.bias_at[column][sample] = float(block[column][sample - offset])

    def _truth(self, buckets: BlockBuckets, block: Mapping[str, np.ndarray]) -> None:
        for when, suffix in WHEN:
            for name in self.estimates:
                ex = block[f"{name}_x{suffix}"] - block[TRUE_X]
                ey = block[f"{name}_y{suffix}"] - block[TRUE_Y]
                self.errors[when][name].add(buckets, ey)
                self.sums[when][name] = self.sums[when][name].add(ex, ey)



def _grid(source: Source, buckets: int) -> BucketGrid:
    """The display buckets of the log, from its first and last time and its length."""
    if source.samples < 1:
        raise InputError("the tables hold no sample to report", where="report inputs")
    first = float(source.rows(["t"], 0, 1)["t"][0])
    last = float(source.rows(["t"], source.samples - 1, source.samples)["t"][0])
    return BucketGrid(first, last, source.samples, buckets)


def build_digest(source: Source, documents: ReportDocuments, bias_columns: Sequence[str], truth: bool,
                 buckets: int = DISPLAY_BUCKETS) -> ReportDigest:
    """Read the log's columns block by block into the report's digest.

    Parameters
    ----------
    source : Source
        Columns ``t``, ``yr_lo``, ``yr_hi``, every estimate's ``_x|_y|_sxx|_sxy|_syy``
        and ``_x_corr|_y_corr``, the bias columns and, with ``truth``,
        ``true_x|true_y`` (the truth at the sample times) [s, m, m^2, rad].
    documents : ReportDocuments
        check.json, provenance, diagnostics, metadata and labels.
    bias_columns : sequence of str
        The ``<system>_bias<j>`` columns, system by system.
    truth : bool
        Whether the source holds the truth.
    buckets : int
        Display buckets of every time series.

    Raises
    ------
    InputError
        No sample, or a time axis that is not finite and non-decreasing.
    """
    return with_documents(documents, digest_tables(source, documents.systems, documents.rls_diagnostics, bias_columns, truth, buckets))


@dataclass(frozen=True)
class TableDigest:
    """The part of a :class:`ReportDigest` read from the log's columns, and what it was read for.

    Attributes
    ----------
    systems : tuple of str
        The measuring systems whose columns were read, in config order (the MLE besides them).
    rls_diagnostics : mapping
        The RLS diagnostics whose named samples were noted (:func:`plpipe.report.rls_view.named_samples`).
    fields : mapping of str to object
        Every field of :class:`ReportDigest` that is not one of :class:`ReportDocuments`.
    """

    systems: tuple[str, ...]
    rls_diagnostics: Mapping[str, Any]
    fields: Mapping[str, Any]


def digest_tables(source: Source, systems: Sequence[str], rls_diagnostics: Mapping[str, Any], bias_columns: Sequence[str],
                  truth: bool, buckets: int = DISPLAY_BUCKETS) -> TableDigest:
    """The log's columns read block by block into everything of the digest but its documents (see :func:`build_digest`).

    ``systems`` and ``rls_diagnostics`` are what the documents will hold
    (check.json's systems, bias.parquet's diagnostics): the report's tables
    can be read before check.json is written (:mod:`plpipe.stages.report`).
    """
    systems = tuple(systems)
    estimates = (*systems, MLE)
    grid = _grid(source, buckets)
    named = named_samples(rls_diagnostics, grid.samples)
    scan = _Pass(grid, estimates, bias_columns, named, truth)
    for block in read_ahead(source.blocks(scan.columns())):  # the next block is decoded meanwhile (Arrow frees the GIL)
        scan.add(block)
    scan.cursor.close()
    grouped = bias_columns_by_system(systems, bias_columns)
    envelopes = {when: {name: b.result() for name, b in builders.items()} for when, builders in scan.y.items()}
    fields = {
        "timeline": Timeline(grid.samples, grid.t_first, grid.t_last, scan.times),
        "before": envelopes["before"],
        "after": envelopes["after"],
        "laser": scan.band.result(),
        "biases": {system: {c: scan.biases[c].result() for c in names} for system, names in grouped.items()},
        "bias_at": scan.bias_at,
        "final_biases": scan.final,
        "path": streamed_path_view(source, estimates, scan.reference_x.reference(), grid, POSES_PER_PATH),
        "truth": _truth_digest(scan) if truth else None,
    }
    return TableDigest(systems, rls_diagnostics, fields)


def with_documents(documents: ReportDocuments, tables: TableDigest) -> ReportDigest:
    """The digest of ``tables`` and ``documents``; an error if the tables were read for other systems or diagnostics."""
    if tables.systems != documents.systems or tables.rls_diagnostics != documents.rls_diagnostics:
        raise ValueError("the tables were digested for other systems or RLS diagnostics than the documents hold")
    return ReportDigest(**documents.documents(), **tables.fields)


def _truth_digest(scan: _Pass) -> TruthDigest:
    return TruthDigest(
        before={name: b.result() for name, b in scan.errors["before"].items()},
        after={name: b.result() for name, b in scan.errors["after"].items()},
        sums={name: (scan.sums["before"][name], scan.sums["after"][name]) for name in scan.estimates},
    )


def digest_of_inputs(inputs: ReportInputs, block_rows: int = CHUNK_ROWS, buckets: int = DISPLAY_BUCKETS) -> ReportDigest:
    """The digest of whole columns held in memory, read in blocks of ``block_rows`` as a log on disk would be."""
    columns = inputs.columns()
    if inputs.truth is not None:
        t = np.asarray(columns["t"], dtype=float)
        columns[TRUE_X], columns[TRUE_Y] = truth_on_samples(t, *(np.asarray(inputs.truth[c], dtype=float) for c in "txy"))
    source = ArraySource(columns, len(columns["t"]), block_rows)
    return build_digest(source, inputs, inputs.bias_columns(), inputs.truth is not None, buckets)


def as_digest(report: ReportDigest | ReportInputs) -> ReportDigest:
    """A digest as it is, whole columns digested."""
    return report if isinstance(report, ReportDigest) else digest_of_inputs(report)

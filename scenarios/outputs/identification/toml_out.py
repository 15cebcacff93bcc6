"""``identified.toml`` of a static fit: the identified values as a partial plant parameter file.

The file is written by the parameter-file writer (:func:`pam_axis.twin.param_files.dump_parameters`): one
table per parameter dataclass, keys = field names, values SI, each commented with its unit and its source
``identified from <files>, <date>, +-<standard error>`` (a given value, such as the muscle length the
contractions refer to, says why it is given). This module only says what goes in.
"""

from __future__ import annotations

from pam_axis.twin.identification.result import Estimate, FitResult
from pam_axis.twin.param_files import dump_parameters, identified_source


def identified_sources(result: FitResult, date: str) -> dict[str, str]:
    """Return the source of each ``table.key`` of the result, in the order of its estimates."""
    groups: dict[str, list[Estimate]] = {}
    for e in result.estimates:
        groups.setdefault(f"{e.table}.{e.key}", []).append(e)
    sources = {}
    for path, items in groups.items():
        items.sort(key=lambda e: -1 if e.index is None else e.index)
        if all(e.kind == "given" for e in items):
            sources[path] = items[0].note
            continue
        errors = [e.std_error for e in items]
        source = identified_source(result.files, date, errors[0] if items[0].index is None else errors)
        extra = "; ".join(dict.fromkeys(e.note for e in items if e.note))
        sources[path] = f"{source}; {extra}" if extra else source
    return sources


def identified_toml(result: FitResult, date: str) -> str:
    """Render the text of ``identified.toml`` for one fit.

    Parameters
    ----------
    result : FitResult
        The fit.
    date : str
        The date written into the text (ISO format).
    """
    from pam_axis.provenance import version_line

    sources = identified_sources(result, date)
    header = (
        f"{result.title}: a partial plant parameter file (SI; keys as in the parameter set).\n"
        f"{identified_source(result.files, date)}; standard errors after +-, see report.md.\n"
        f"{version_line()}"
    )
    return dump_parameters(result.parameters(), keys=sources, sources=sources, header=header)

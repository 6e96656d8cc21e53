"""The synthesis engines' names, in one place (no imports: the design-file reader, which
must answer a malformed file before python-control loads, checks its engine against them)."""

__all__ = ["ENGINES", "REQUESTABLE"]

#: Every engine a design's Q can come from, by the name its result class carries
#: (``HinfResult.engine`` ...): the names design.json stores and its reader accepts.
ENGINES = ("hinf", "convex", "fixed", "fsp")
#: What ``[design] engine`` accepts: "best" chooses among all four (the FSP is a candidate of
#: "best" only).
REQUESTABLE = ("best", "hinf", "convex", "fixed")

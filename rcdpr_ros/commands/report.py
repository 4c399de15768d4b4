"""``rcdpr report``: the reproduction report of the paper's section 4 (markdown or JSON)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .output_paths import check_output_file


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``report`` subcommand and its options."""
    parser = subparsers.add_parser(
        'report', help="reproduction report: the paper's section-4 claims vs the numbers computed here",
        description="Compute every claim of the paper's section 4 (plus the Case-1 rank claim of 3.2 and the "
                    'conclusion) in both formulations and say whether it holds; also the workspace gain of '
                    'placing the sliders with the planner. Markdown on stdout or in --out.')
    parser.add_argument('--out', metavar='FILE', help='write the markdown here (e.g. docs/reproduction.md)')
    parser.add_argument('--grid', nargs=2, type=int, default=(21, 21), metavar=('NX', 'NY'),
                        help='grid of the reconfiguration workspace sweeps (default 21 21)')
    parser.add_argument('--no-extension', action='store_true', help='skip the workspace sweeps')
    parser.add_argument('--json', action='store_true', help='print the claims as one JSON object')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr report``: build the reproduction report, print it (JSON or Markdown) or write
    ``--out``."""
    from ..analysis.report import build_report, render_markdown
    if args.out:
        check_output_file(args.out)
    report = build_report(workspace_grid_size=tuple(args.grid), include_extension=not args.no_extension)
    if args.json:
        print(json.dumps(report.as_dict()))
        return 0
    text = render_markdown(report)
    if args.out:
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        counts: dict = {}
        for c in report.claims:
            counts[c.verdict] = counts.get(c.verdict, 0) + 1
        print(f'wrote {path}: {len(report.claims)} claims (' + ', '.join(f'{n} {v}' for v, n in sorted(counts.items()))
              + ')')
    else:
        print(text)
    return 0

"""An import-linter contract: no package imports another package's private module.

A wildcard in import-linter stands for a whole module name, so "ingest._*"
cannot be written as a forbidden module; this contract finds the private
modules itself, so a new one is covered without editing a list.
"""

from __future__ import annotations

from importlinter import Contract, ContractCheck, fields, output


class NoForeignPrivateImports(Contract):
    """Modules of one root package may import only public modules of the others."""

    packages = fields.ListField(subfield=fields.StringField())

    def check(self, graph, verbose: bool) -> ContractCheck:
        roots = set(self.packages)  # type: ignore[arg-type]
        broken = []
        for importer in sorted(graph.modules):
            top = importer.split(".")[0]
            if top not in roots:
                continue
            for imported in sorted(graph.find_modules_directly_imported_by(importer)):
                parts = imported.split(".")
                if (
                    parts[0] in roots
                    and parts[0] != top
                    and any(p.startswith("_") for p in parts[1:])
                ):
                    lines = [
                        d["line_number"]
                        for d in graph.get_import_details(importer=importer, imported=imported)
                    ]
                    broken.append(
                        f"{importer} imports {imported} (line {', '.join(map(str, lines))})"
                    )
        return ContractCheck(kept=not broken, metadata={"broken": broken})

    def render_broken_contract(self, check: ContractCheck) -> None:
        for line in check.metadata["broken"]:
            output.print_error(line)
            output.new_line()

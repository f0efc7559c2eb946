"""A contract type import-linter lacks: an allow-list ("these modules import only those").

import-linter's own contracts forbid; a leaf module is better described by what it may import.
Used in pyproject.toml for the settings modules and the wire contract (proto).
"""

from __future__ import annotations

import sys

from grimp import ImportGraph
from importlinter import Contract, ContractCheck, fields, output
from importlinter.domain.helpers import module_expressions_to_modules


class AllowedImportsContract(Contract):
    """Each module in `source_modules` imports (directly) only modules in `allowed_modules`, the
    standard library, or other source modules. Direct imports suffice: a leaf that imports only
    leaves and third-party packages cannot reach anything else.

    Options: source_modules, allowed_modules (module expressions, wildcards allowed; a module
    allows its submodules too).
    """

    type_name = "allowed_imports"

    source_modules = fields.SetField(subfield=fields.ModuleExpressionField())
    allowed_modules = fields.SetField(subfield=fields.ModuleExpressionField())

    def check(self, graph: ImportGraph, verbose: bool) -> ContractCheck:
        sources = {
            module.name
            for module in module_expressions_to_modules(graph, self.source_modules)  # type: ignore[arg-type]
        }
        allowed = {
            module.name
            for module in module_expressions_to_modules(graph, self.allowed_modules)  # type: ignore[arg-type]
        }
        violations = []
        for source in sorted(sources):
            for imported in sorted(graph.find_modules_directly_imported_by(source)):
                if not self._permitted(imported, sources | allowed):
                    details = graph.get_import_details(importer=source, imported=imported)
                    lines = ", ".join(str(detail["line_number"]) for detail in details)
                    violations.append(f"{source} imports {imported} (line {lines})")
        return ContractCheck(kept=not violations, metadata={"violations": violations})

    @staticmethod
    def _permitted(imported: str, permitted: set[str]) -> bool:
        if imported.split(".")[0] in sys.stdlib_module_names:
            return True
        parts = imported.split(".")
        return any(".".join(parts[:length]) in permitted for length in range(1, len(parts) + 1))

    def render_broken_contract(self, check: ContractCheck) -> None:
        for violation in check.metadata["violations"]:
            output.print_error(f"- {violation}", bold=False)

"""The paper's experiments: specs (run graphs at a budget scale), the runner (local pool or Ray)
and the Markdown report."""

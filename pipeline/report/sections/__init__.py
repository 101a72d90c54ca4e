"""The report's sections: each module adds its headings, text, tables and figures to a
:class:`pipeline.report.markdown.Document`."""

"""Reports: tables, paired comparisons, failure classes and figures (rules/policy.smk, rules/report.smk)."""

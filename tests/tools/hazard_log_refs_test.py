#!/usr/bin/python3
"""docs/hazard_log.md cites fault-matrix rows as FM n "row name": every such
citation must name row n of the matrix as `cutbox-faults --list` gives it now,
every row must be cited, and every known-finding row (a hazard the
box alone does not close, `cutbox-faults --list-findings`) must be cited by
number and name among the residual risks, marked FINDING.

    hazard_log_refs_test.py CUTBOX_FAULTS_BINARY HAZARD_LOG_MD
"""

import re
import subprocess
import sys
import unittest

BIN, DOC = sys.argv[1], sys.argv[2]


def run(*args):
    return subprocess.run([BIN, *args], check=True, stdout=subprocess.PIPE, text=True).stdout


class HazardLogRefs(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.rows = [line for line in run("--list").splitlines() if line]
        cls.findings = [line.split("\t", 1) for line in run("--list-findings").splitlines() if line]
        with open(DOC) as f:
            cls.text = f.read()

    def test_every_citation_names_its_row(self):
        wrapped = re.search(r"FM\s*\n\s*\d+", self.text)
        self.assertIsNone(wrapped, "a citation broken across lines is not checked: keep 'FM n' on one line")
        cites = re.findall(r'FM (\d+) "([^"]+)"', self.text)
        self.assertGreater(len(cites), 20)
        for n, name in cites:
            i = int(n)
            self.assertTrue(1 <= i <= len(self.rows), f"FM {n} does not exist ({len(self.rows)} rows)")
            self.assertEqual(self.rows[i - 1], name, f"FM {n}")

    def test_every_row_is_cited(self):
        cited = set()
        for m in re.finditer(r"FM ((?:\d+(?:-\d+)?(?:, )?)+)", self.text):
            for part in m.group(1).split(","):
                part = part.strip()
                if "-" in part:
                    a, b = part.split("-")
                    cited.update(range(int(a), int(b) + 1))
                elif part:
                    cited.add(int(part))
        missing = [f"{i} {self.rows[i - 1]}" for i in range(1, len(self.rows) + 1) if i not in cited]
        self.assertEqual(missing, [], "rows of the fault matrix not cited in the hazard log")

    def test_every_finding_is_a_residual_risk(self):
        self.assertIn("## Residual risks", self.text)
        residual = self.text.split("## Residual risks", 1)[1]
        for n, name in self.findings:
            self.assertEqual(self.rows[int(n) - 1], name, f"--list-findings row {n}")
            cite = f'FINDING FM {n} "{name}"'
            self.assertTrue(cite in residual, f"{cite}: not among the residual risks")


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)

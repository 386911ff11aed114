#!/usr/bin/python3
"""docs/hazard_log.md cites fault-matrix rows as FM n "row name": every such
citation must name row n of the matrix as `cutbox-faults --list` gives it now,
and every row must be cited (issue 6).

    hazard_log_refs_test.py CUTBOX_FAULTS_BINARY HAZARD_LOG_MD
"""

import re
import subprocess
import sys
import unittest

BIN, DOC = sys.argv[1], sys.argv[2]


class HazardLogRefs(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        out = subprocess.run([BIN, "--list"], check=True, stdout=subprocess.PIPE, text=True).stdout
        cls.rows = [line for line in out.splitlines() if line]
        with open(DOC) as f:
            cls.text = f.read()

    def test_every_citation_names_its_row(self):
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


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)

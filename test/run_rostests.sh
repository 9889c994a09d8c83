#!/usr/bin/env bash
# Run every rostest of the package through catkin (add_rostest in CMakeLists.txt) and
# print a summary. Exits non-zero if any test failed or errored, or if none ran.
set -uo pipefail
ws="$(cd "$(dirname "$0")/../.ws" && pwd)"
cd "$ws"
# Bundles the tests need and the repository does not ship (forward_unseen_post.test).
python "$(dirname "$0")/rostest/make_test_bundles.py" "$ws/test_bundles" || exit 1
rm -rf build/test_results/trav_nav "${ROS_HOME:-$HOME/.ros}/test_results/trav_nav"
catkin_make run_tests_trav_nav > "$ws/run_tests.log" 2>&1
rc=$?
if [ $rc -ne 0 ]; then tail -60 "$ws/run_tests.log"; fi
summary=$(catkin_test_results build/test_results/trav_nav 2>&1)
status=$?
# rosunit records a unittest skip as a pass: tests that skip leave <results xml>.skipped with the
# reason (test/rostest/move_base_check.py), counted here so that the summary shows them as skips.
mapfile -t skipped < <(find build/test_results/trav_nav "${ROS_HOME:-$HOME/.ros}/test_results/trav_nav" -name '*.skipped' 2>/dev/null)
# catkin_test_results' own "N skipped" is always 0 here: ours replaces it (or is appended).
echo "$summary" | grep -vE '^Skipping' | sed -E -e "/^Summary: .* skipped$/ s/[0-9]+ skipped$/${#skipped[@]} skipped/" \
  -e "/^Summary: /{/skipped$/!s/$/, ${#skipped[@]} skipped/}" || true
for f in "${skipped[@]}"; do echo "SKIPPED $(basename "$f" .xml.skipped): $(cat "$f")"; done
total=$(echo "$summary" | sed -nE 's/^Summary: ([0-9]+) tests.*/\1/p')
if [ "${total:-0}" = 0 ]; then echo "rostest: no test ran"; exit 1; fi
if [ $status -ne 0 ] || [ $rc -ne 0 ]; then
  grep -lE '<(failure|error)' build/test_results/trav_nav/*.xml 2>/dev/null | while read -r f; do echo "--- $f"; head -c 3000 "$f"; echo; done
  exit 1
fi

#pragma once
// How every view words and rounds a goal decision (docs/goal.md): the table, the diagnose text,
// the HTML pages and the archive page print these strings, so that they agree to the digit.

#include <string>

#include "lever/estimation/goal.hpp"

namespace lever {

/// p_exceeds as printed: three decimals.
std::string probability_text(double p);

/// "meets", "EXCEEDS" or "undecided" (the table's and pages' word; the JSON's is to_string).
std::string decision_word(GoalDecision d);

/// The CSS class of the decision's word on a page: "within", "exceeds", "undecided".
std::string decision_class(GoalDecision d);

/// The sentence: "meets the 10 mrad/s goal: P(total > 10 mrad/s) = 0.012 (meets below 0.05,
/// exceeds above 0.95); total 3.1 to 7.9 mrad/s at 95%".
std::string goal_sentence(const GoalAssessment& g);

}  // namespace lever

"""Worked solutions of the lessons' exercises, one module a lesson (``lessonNN``).

Open one when stuck with ``slamedu.exercises.solution(lesson, name)``; try the exercise first: the
checkers say what is wrong without giving the answer away. The tests run every checker against
these solutions.
"""

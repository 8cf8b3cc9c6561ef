# @package _global_
# §4.1 as written: population 200, 500 generations, 60 s episodes (the section defaults).

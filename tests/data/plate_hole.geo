// A 100 x 60 mm plate with a round hole (radius 12 mm at x = -15 mm), for sssph's tests
// and the "Shapes" page: gmsh -2 plate_hole.geo -format msh41 -o plate_hole.msh
lc = 0.004;
Point(1) = {-0.05, -0.03, 0, lc}; Point(2) = {0.05, -0.03, 0, lc};
Point(3) = {0.05, 0.03, 0, lc};   Point(4) = {-0.05, 0.03, 0, lc};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Point(5) = {-0.015, 0, 0, lc};
Point(6) = {-0.003, 0, 0, lc}; Point(7) = {-0.015, 0.012, 0, lc};
Point(8) = {-0.027, 0, 0, lc}; Point(9) = {-0.015, -0.012, 0, lc};
Circle(5) = {6, 5, 7}; Circle(6) = {7, 5, 8}; Circle(7) = {8, 5, 9}; Circle(8) = {9, 5, 6};
Curve Loop(1) = {1, 2, 3, 4}; Curve Loop(2) = {5, 6, 7, 8};
Plane Surface(1) = {1, 2};
Physical Curve("bottom") = {1}; Physical Curve("right") = {2};
Physical Curve("top") = {3};    Physical Curve("hot") = {4};
Physical Curve("hole") = {5, 6, 7, 8};
Physical Surface("plate") = {1};

// Ellipsoidal cap meshed without structure (kept for comparison with pdms_cap.geo, Ry > 0: results/gmsh/ellipse_convergence.csv): a cylinder (radius Rc, height H) topped by the cap
// (height h) of an ellipsoid whose radii of curvature at the summit are Rx (in the x-z plane)
// and Ry (in the y-z plane): semi-axes Rx (x), sqrt(Rx Ry) (y), Rx (z).  Summit at the origin,
// body in z <= 0, half model y >= 0 when half = 1.  All-hex mesh: tetrahedra of size lc
// (lc_contact within r_contact of the summit), each split into four hexahedra.
SetFactory("OpenCASCADE");
Geometry.OCCBoundsUseStl = 1;  // tight bounding boxes of the B-spline cap (for Surface In BoundingBox)
DefineConstant[
  Rx = {9.42e-3, Name "Rx"}, Ry = {4.7e-3, Name "Ry"}, h = {2e-3, Name "h"},
  Rc = {15e-3, Name "Rc"}, H = {6e-3, Name "H"},
  lc = {3e-3, Name "lc"}, lc_contact = {0.8e-3, Name "lc_contact"},
  r_contact = {2.5e-3, Name "r_contact"}, half = {1, Name "half"}
];
c = Rx;
Cylinder(1) = {0, 0, -(H + h), 0, 0, H, Rc};
Sphere(2) = {0, 0, -c, c};
Rotate {{0, 1, 0}, {0, 0, -c}, Pi / 2} { Volume{2}; }  // the poles of its parametrisation off the cap
Dilate {{0, 0, -c}, {1, Sqrt(Rx * Ry) / c, 1}} { Volume{2}; }
Cylinder(3) = {0, 0, -h, 0, 0, h, Rc};
BooleanIntersection(4) = { Volume{2}; Delete; }{ Volume{3}; Delete; };
BooleanUnion(5) = { Volume{1}; Delete; }{ Volume{4}; Delete; };
v() = Volume{:};
If (half)
  Box(10) = {-2 * Rc, 0, -2 * (H + h), 4 * Rc, 2 * Rc, 4 * (H + h)};
  BooleanIntersection{ Volume{v()}; Delete; }{ Volume{10}; Delete; }
EndIf
e = 1e-6;
a = Rx * Sqrt(1 - ((c - h) / c)^2);  // the larger semi-axis of the cap base
bottom() = Surface In BoundingBox{-2 * Rc, -2 * Rc, -(H + h) - e, 2 * Rc, 2 * Rc, -(H + h) + e};
sym() = Surface In BoundingBox{-2 * Rc, -e, -2 * (H + h), 2 * Rc, e, e};
contact() = Surface In BoundingBox{-a - 1e-5, -a - 1e-5, -h - 1e-5, a + 1e-5, a + 1e-5, 1e-5};
contact() -= sym();
free() = Abs(CombinedBoundary{ Volume{:}; });
free() -= bottom();
free() -= sym();
free() -= contact();
Physical Surface("bottom") = {bottom()};
If (half)
  Physical Surface("symmetry") = {sym()};
EndIf
Physical Surface("contact") = {contact()};
Physical Surface("free") = {free()};
Physical Volume("body") = {Volume{:}};
Field[1] = Ball;
Field[1].Radius = r_contact;
Field[1].Thickness = 2 * r_contact;
Field[1].VIn = lc_contact;
Field[1].VOut = lc;
Background Field = 1;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.SubdivisionAlgorithm = 2;

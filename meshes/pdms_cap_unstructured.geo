// The PDMS cap of pdms_cap.geo meshed without structure (kept for comparison, see results/gmsh/cap_causes.csv): a cylinder (radius Rc,
// height H) topped by a spherical cap (radius of curvature R, height h), summit at the
// origin, body in z <= 0; half model y >= 0 when half = 1.  All-hex mesh: gmsh meshes
// tetrahedra of size lc (lc_contact within r_contact of the summit) and splits each into
// four hexahedra (Mesh.SubdivisionAlgorithm = 2), so the hexes are about half as large.
// Every DefineConstant can be set from the scene: [geometry.parameters] lc = 2e-3.
SetFactory("OpenCASCADE");
DefineConstant[
  R = {9.42e-3, Name "R"}, h = {2e-3, Name "h"}, Rc = {15e-3, Name "Rc"}, H = {6e-3, Name "H"},
  lc = {3e-3, Name "lc"}, lc_contact = {0.8e-3, Name "lc_contact"},
  r_contact = {2.5e-3, Name "r_contact"}, half = {1, Name "half"}
];
Cylinder(1) = {0, 0, -(H + h), 0, 0, H, Rc};
Sphere(2) = {0, 0, -R, R};
Cylinder(3) = {0, 0, -h, 0, 0, h, Rc};
BooleanIntersection(4) = { Volume{2}; Delete; }{ Volume{3}; Delete; };
BooleanUnion(5) = { Volume{1}; Delete; }{ Volume{4}; Delete; };
v() = Volume{:};
If (half)
  Box(10) = {-2 * Rc, 0, -2 * (H + h), 4 * Rc, 2 * Rc, 4 * (H + h)};
  BooleanIntersection{ Volume{v()}; Delete; }{ Volume{10}; Delete; }
EndIf
Coherence;
e = 1e-6;
a = Sqrt(2 * R * h - h * h);
bottom() = Surface In BoundingBox{-2 * Rc, -2 * Rc, -(H + h) - e, 2 * Rc, 2 * Rc, -(H + h) + e};
sym() = Surface In BoundingBox{-2 * Rc, -e, -2 * (H + h), 2 * Rc, e, e};
contact() = Surface In BoundingBox{-a - e, -a - e, -h - e, a + e, a + e, e};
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
